"""Compiled per-tick arithmetic of the tracking controllers (numba, issue 12): the one owner of numba.

Each control tick of a rollout ran hundreds of ~1 us numpy and Python-float operations on 3-vectors and
3 x 3 matrices (the VBOC's error state, its legs' torque maps and QP bounds, the clipping of its answer;
the landing's balance wrench and its non-negative least squares; the flight's landing pose; the record of
the torques). Here they are ``@njit(cache=True)`` kernels, one call each a tick: the arithmetic written out
as before, operation by operation, in IEEE double precision without ``fastmath`` (the same numbers but
where a library routine did its own rounding: numpy's 3 x 3 and 12 x 24 products, its SIMD ``arctan2``,
SciPy's NNLS; see each kernel). The QP solvers (OSQP, DAQP) and MuJoCo stay outside.

Imported on the tracking path only (by the controllers' and phases' constructors, the recorder's first
tick), never by ``jumpcli plan``, a command's help or its validation: importing numba costs ~0.17 s and
loading the compiled kernels from numba's cache ~0.3 s a process (LLVM's set-up, then a few ms a kernel);
compiling them, the first process after an install (or after this file changes), ~14 s on this 2-core
machine under load (2026-12-17). numba keeps the machine code next to this file (``__pycache__``) or, where
the package is not writable, in its user cache directory (``$XDG_CACHE_HOME/numba``); ``NUMBA_CACHE_DIR``
overrides both.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["FEET_NUMBERS", "FEET_TICK", "FLIGHT_NUMBERS", "LANDING_GAINS", "flight_landing_pose",
           "centroidal_omega", "centroidal_omega_attitude", "torque_free_turn_rate", "exp_scaled_into", "foot_forces_joint_torques", "gait_feet", "gait_leg_torques", "gait_mpc_setup", "gait_qp_answer",
           "gait_qp_data", "gait_tick_feet", "gait_tick_torques", "eliminate_into", "inverse_dynamics_tau_by_legs", "takeoff_swing_torques", "knees_sweep", "landing_forces", "landing_stance_torques", "level_error_rows", "nnls", "record_clamped",
           "saturated_joints", "vboc_clip", "vboc_constants", "vboc_qp_data", "vboc_row_scale_part",
           "vboc_row_scale_table", "vboc_sample_clip", "vboc_scaled_qp_data",
           "vboc_sample_qp_data", "vboc_sample_table"]

# Status codes the kernels answer.
OK = 0
NONFINITE = 1          # a non-finite input or intermediate: the caller takes its checked path
NO_LOG = 2             # the rotation's log is undefined here (far from a rotation): the caller's numpy path
NNLS_MAXITER = 3       # the NNLS did not converge in its iterations

_SMALL_ANGLE_RAD = 1e-4         # jumpcli.plan.so3's
_NEAR_PI_SWITCH_RAD = 2.0


@njit(cache=True)
def _max(a: float, b: float) -> float:
    """Python's ``max(a, b)`` (the first unless the second is larger: signed zeros as Python)."""
    return b if b > a else a


@njit(cache=True)
def _min(a: float, b: float) -> float:
    """Python's ``min(a, b)``."""
    return b if b < a else a


@njit(cache=True)
def _log_rows(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float, r20: float, r21: float,
              r22: float, out: np.ndarray) -> bool:
    """:func:`jumpcli.plan.so3.log_rows` of the matrix given by its entries, into ``out`` (3,); False where it
    answers None (a non-finite matrix, or one so far from a rotation that the near-pi axis is undefined).
    (``math.atan2`` is libm's; so3 takes numpy's, which may be its SIMD one, 1 ulp off in some cases.)"""
    if not math.isfinite(r00 + r01 + r02 + r10 + r11 + r12 + r20 + r21 + r22):
        return False
    sx, sy, sz = 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)
    theta = math.atan2(math.sqrt(sx * sx + sy * sy + sz * sz), 0.5 * (r00 + r11 + r22 - 1.0))
    if theta > _NEAR_PI_SWITCH_RAD:
        cos_t = math.cos(theta)
        d = 1.0 - cos_t
        d0, d1, d2 = (r00 - cos_t) / d, (r11 - cos_t) / d, (r22 - cos_t) / d
        big = _max(_max(d0, d1), d2)
        if d0 == big:
            c0, c1, c2 = d0, 0.5 * (r10 + r01) / d, 0.5 * (r20 + r02) / d
        elif d1 == big:
            c0, c1, c2 = 0.5 * (r01 + r10) / d, d1, 0.5 * (r21 + r12) / d
        else:
            c0, c1, c2 = 0.5 * (r02 + r20) / d, 0.5 * (r12 + r21) / d, d2
        norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not norm > 0.0:
            return False
        ax, ay, az = c0 / norm, c1 / norm, c2 / norm
        signed = -theta if ax * sx + ay * sy + az * sz < 0.0 else theta
        out[0], out[1], out[2] = signed * ax, signed * ay, signed * az
        return True
    factor = 1.0 + theta * theta / 6.0 if theta < _SMALL_ANGLE_RAD else theta / math.sin(theta)
    out[0], out[1], out[2] = factor * sx, factor * sy, factor * sz
    return True


# ----------------------------------------------------------------------------------------------- VBOC


@njit(cache=True)
def vboc_qp_data(p: np.ndarray, R: np.ndarray, v: np.ndarray, w: np.ndarray, feet: np.ndarray,
                 offset: np.ndarray, R_d_T: np.ndarray, BtP: np.ndarray, f_d: np.ndarray, stance: np.ndarray,
                 lu_stance: np.ndarray, lu_swing: np.ndarray, q_joint: np.ndarray, R_trunk: np.ndarray,
                 legs: np.ndarray, radius: float, inv_torque_limit: np.ndarray, torque_rows: bool, infty: float,
                 A_flat: np.ndarray, A_index: np.ndarray, s_out: np.ndarray, q_out: np.ndarray,
                 lu_out: np.ndarray) -> int:
    """The VBOC's QP data of one tick (:meth:`jumpcli.control.takeoff.VBOCController.command_error_state`).

    Args:
        p, R, v, w, feet: the tracking state (3,), (3, 3), (3,), (3,), (4, 3) (world; body rates).
        offset, R_d_T, BtP, f_d: plan sample k's error-state offset (24,), ``R_d^T`` (3, 3), ``B^T P / h``
            (12, 24) and planned forces (4, 3).
        stance: (4,) bool, the feet the QP may push with.
        lu_stance, lu_swing: (2, 4, 7) sample k's cone-row bounds [l; u] in stance and in swing.
        q_joint, R_trunk: (12,) joint angles and (3, 3) the trunk's rotation (read when ``torque_rows``).
        legs: (4, 16) the legs' floats (:attr:`jumpcli.robots.kinematics.LegGeometry.per_leg_table`).
        radius: the feet's sphere radius, m; inv_torque_limit: (12,) 1 / the motors' limits, 1/(N m).
        torque_rows: whether the QP has the joint-torque rows; infty: the solver's infinity.
        A_flat, A_index: the constraint matrix's values (flat) and where each foot's torque block's nine
            entries go in it ((4, 9), row-major): written when ``torque_rows``.

    Writes ``s_out`` (24,) the error state (:func:`jumpcli.plan.linearize.error_state`), ``q_out`` (12,)
    ``B^T P s / h`` and ``lu_out`` (2, 40) the row bounds (cone rows by stance, then the torque rows
    ``-1 - M f_d <= M du <= 1 - M f_d`` of the feet in stance, free for the others), with ``M`` the legs'
    torque maps ``diag(1 / tau_max) J^T R_trunk^T`` at the contact points (:meth:`LegGeometry.torque_maps`).

    Returns:
        OK; NO_LOG (the attitude error's log undefined: nothing written); NONFINITE (``q`` not finite).
    """
    # R_d^T R row by row, then its log: the error state's eta.
    M = np.empty((3, 3))
    for i in range(3):
        a0, a1, a2 = R_d_T[i, 0], R_d_T[i, 1], R_d_T[i, 2]
        for j in range(3):
            M[i, j] = a0 * R[0, j] + a1 * R[1, j] + a2 * R[2, j]
    eta = np.empty(3)
    if not _log_rows(M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2], eta):
        return NO_LOG
    for i in range(3):
        s_out[i] = p[i] - offset[i]
        s_out[3 + i] = eta[i] - offset[3 + i]
        s_out[6 + i] = v[i] - offset[6 + i]
        s_out[9 + i] = w[i] - offset[9 + i]
    for k in range(4):
        for i in range(3):
            s_out[12 + 3 * k + i] = feet[k, i] - offset[12 + 3 * k + i]
    finite = True
    for r in range(12):
        acc = 0.0
        for c in range(24):
            acc += BtP[r, c] * s_out[c]
        q_out[r] = acc
        finite = finite and math.isfinite(acc)
    if not finite:
        return NONFINITE
    for k in range(4):
        src = lu_stance if stance[k] else lu_swing
        for j in range(7):
            lu_out[0, 7 * k + j] = src[0, k, j]
            lu_out[1, 7 * k + j] = src[1, k, j]
    if not torque_rows:
        for j in range(28, 40):
            lu_out[0, j] = -infty
            lu_out[1, j] = infty
        return OK
    # The legs' Jacobians at the contact points (LegGeometry._jacobian_rows, d = R^T (0, 0, -r)), then per leg
    # row j of its torque map: (R @ column j of J) / tau_max.
    d0, d1, d2 = -radius * R_trunk[2, 0], -radius * R_trunk[2, 1], -radius * R_trunk[2, 2]
    Mk = np.empty((3, 3))
    for k in range(4):
        lat, l1, l2 = legs[k, 3], legs[k, 4], legs[k, 5]
        s0, s1, s2 = legs[k, 7], legs[k, 8], legs[k, 9]
        q0, q1, q12 = s0 * q_joint[3 * k], s1 * q_joint[3 * k + 1], s1 * q_joint[3 * k + 1] + s2 * q_joint[3 * k + 2]
        c0, n0 = math.cos(q0), math.sin(q0)
        c1, n1, c12, n12 = math.cos(q1), math.sin(q1), math.cos(q12), math.sin(q12)
        z = -l1 * c1 - l2 * c12
        dx1, dz1, dx2, dz2 = l1 * c1 + l2 * c12, l1 * n1 + l2 * n12, l2 * c12, l2 * n12
        yx, yy = -c0 * d2 + n0 * d1, -n0 * d0
        # columns (x_j, y_j, z_j) of J_k, the joints' signs applied
        x0, y0, z0 = s0 * 0.0, s0 * (-lat * n0 - z * c0 - d2), s0 * (lat * c0 - z * n0 + d1)
        x1, y1, z1 = s1 * (dx1 + yx), s1 * (-dz1 * n0 + yy), s1 * (dz1 * c0 + c0 * d0)
        x2, y2, z2 = s2 * (dx2 + yx), s2 * (-dz2 * n0 + yy), s2 * (dz2 * c0 + c0 * d0)
        w0, w1, w2 = inv_torque_limit[3 * k], inv_torque_limit[3 * k + 1], inv_torque_limit[3 * k + 2]
        for i in range(3):
            ri0, ri1, ri2 = R_trunk[i, 0], R_trunk[i, 1], R_trunk[i, 2]
            Mk[0, i] = w0 * (ri0 * x0 + ri1 * y0 + ri2 * z0)
            Mk[1, i] = w1 * (ri0 * x1 + ri1 * y1 + ri2 * z1)
            Mk[2, i] = w2 * (ri0 * x2 + ri1 * y2 + ri2 * z2)
        for a in range(3):
            for b in range(3):
                A_flat[A_index[k, 3 * a + b]] = Mk[a, b]
            if stance[k]:
                mf = Mk[a, 0] * f_d[k, 0] + Mk[a, 1] * f_d[k, 1] + Mk[a, 2] * f_d[k, 2]
                lu_out[0, 28 + 3 * k + a] = -1.0 - mf
                lu_out[1, 28 + 3 * k + a] = 1.0 - mf
            else:
                lu_out[0, 28 + 3 * k + a] = -infty
                lu_out[1, 28 + 3 * k + a] = infty
    return OK


@njit(cache=True)
def vboc_clip(du: np.ndarray, f_d: np.ndarray, lo_z: np.ndarray, hi_z: np.ndarray, stance: np.ndarray, mu: float,
              out: np.ndarray) -> None:
    """(4, 3) ``out``: ``f = f_d + du`` (du (12,) from the QP) clipped into ``U`` per stance foot (f_z into
    ``[lo_z, hi_z]`` (4,), then ``|f_x|, |f_y| <= mu f_z``), zero in swing
    (:meth:`jumpcli.control.takeoff.VBOCController._clip`)."""
    for i in range(4):
        if not stance[i]:
            out[i, 0] = out[i, 1] = out[i, 2] = 0.0
            continue
        fz = _min(_max(f_d[i, 2] + du[3 * i + 2], lo_z[i]), hi_z[i])
        lim = mu * fz
        out[i, 0] = _min(_max(f_d[i, 0] + du[3 * i], -lim), lim)
        out[i, 1] = _min(_max(f_d[i, 1] + du[3 * i + 1], -lim), lim)
        out[i, 2] = fz


# ----------------------------------------------------------------------------------------------- landing


@njit(cache=True)
def _cholesky_factor(G: np.ndarray, idx: np.ndarray, n: int, L: np.ndarray) -> bool:
    """``L[:n, :n]``: the Cholesky factor of ``G[idx[:n], idx[:n]]``; False if a pivot is not positive."""
    for i in range(n):
        for j in range(i + 1):
            acc = G[idx[i], idx[j]]
            for m in range(j):
                acc -= L[i, m] * L[j, m]
            if i == j:
                if not acc > 0.0:
                    return False
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return True


@njit(cache=True)
def _cholesky_solve(G: np.ndarray, rhs: np.ndarray, idx: np.ndarray, n: int, L: np.ndarray, y: np.ndarray,
                    out: np.ndarray) -> bool:
    """``out[idx[:n]]`` = the solution of ``G[idx, idx] z = rhs[idx]`` (symmetric positive definite) by
    Cholesky (``L``, ``y``: scratch); False if a pivot is not positive (not positive definite)."""
    if not _cholesky_factor(G, idx, n, L):
        return False
    for i in range(n):
        acc = rhs[idx[i]]
        for m in range(i):
            acc -= L[i, m] * y[m]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for m in range(i + 1, n):
            acc -= L[m, i] * out[idx[m]]
        out[idx[i]] = acc / L[i, i]
    return True


@njit(cache=True)
def _passive_solve(AtA: np.ndarray, Atb: np.ndarray, passive: np.ndarray, idx: np.ndarray, L: np.ndarray,
                   y: np.ndarray, s: np.ndarray) -> int:
    """``s``: the least squares on the passive set (zero elsewhere); the set's size, or -1 if its system is not
    positive definite."""
    npass = 0
    for j in range(len(s)):
        s[j] = 0.0
        if passive[j]:
            idx[npass] = j
            npass += 1
    return npass if _cholesky_solve(AtA, Atb, idx, npass, L, y, s) else -1


@njit(cache=True)
def nnls(A: np.ndarray, b: np.ndarray, maxiter: int, x: np.ndarray, passive: np.ndarray) -> int:
    """``x`` (n,) >= 0 minimising ``|A x - b|`` (A (m, n) of full column rank, b (m,)): Lawson and Hanson's
    active set, the passive set's least squares by the normal equations (``A^T A``, Cholesky; well posed for
    a regularised fit as the landing's), to SciPy's tolerance ``10 max(m, n) eps``.

    ``passive`` (n,) bool: on entry a guess of the answer's positive variables (the last tick's answer's; none:
    all False), on exit the answer's. A guess whose least squares is positive is the start (the next tick's
    landing usually needs that one solve and the optimality test), any other is dropped for a cold start.
    With ``A`` of full column rank the answer is unique: :func:`scipy.optimize.nnls`'s (Householder QR) to
    rounding, whatever the start.

    Returns:
        OK, or NNLS_MAXITER after ``maxiter`` inner iterations, or NONFINITE if a passive set's system is not
        positive definite.
    """
    m, n = A.shape
    AtA = np.empty((n, n))
    Atb = np.empty(n)
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for r in range(m):
                acc += A[r, i] * A[r, j]
            AtA[i, j] = acc
            AtA[j, i] = acc
        acc = 0.0
        for r in range(m):
            acc += A[r, i] * b[r]
        Atb[i] = acc
    tol = 10.0 * max(m, n) * 2.220446049250313e-16
    idx = np.empty(n, dtype=np.int64)
    L = np.empty((n, n))
    y = np.empty(n)
    s = np.empty(n)
    w = np.empty(n)
    for j in range(n):
        x[j] = 0.0
    npass = _passive_solve(AtA, Atb, passive, idx, L, y, s)
    warm = npass > 0
    for t in range(max(npass, 0)):
        warm = warm and s[idx[t]] > tol
    if warm:
        for j in range(n):
            x[j] = s[j]
    else:
        for j in range(n):
            passive[j] = False
    iters = 0
    while True:
        for i in range(n):
            acc = Atb[i]
            for j in range(n):
                acc -= AtA[i, j] * x[j]
            w[i] = acc
        # the most promising variable not yet passive
        k = -1
        best = tol
        for j in range(n):
            if not passive[j] and w[j] > best:
                best = w[j]
                k = j
        if k < 0:
            return OK
        passive[k] = True
        while True:
            npass = _passive_solve(AtA, Atb, passive, idx, L, y, s)
            if npass < 0:
                return NONFINITE
            smin = np.inf
            for t in range(npass):
                smin = min(smin, s[idx[t]])
            if not smin < 0.0:
                break
            if iters >= maxiter:
                return NNLS_MAXITER
            iters += 1
            # step from x towards s until the first passive variable reaches zero; drop those at zero
            alpha = np.inf
            for t in range(npass):
                j = idx[t]
                if s[j] < 0.0:
                    alpha = min(alpha, x[j] / (x[j] - s[j]))
            for j in range(n):
                x[j] += alpha * (s[j] - x[j])
                if passive[j] and x[j] <= tol:
                    passive[j] = False
                    x[j] = 0.0
        for j in range(n):
            x[j] = s[j]


def level_error_rows(R: np.ndarray) -> np.ndarray:
    """(3, 3) the trunk's levelling error ``R^T R_yaw`` (``R_yaw`` the heading of ``R`` (3, 3) alone), entry by
    entry as :func:`landing_forces` forms it: for the numpy log where that kernel's answers NO_LOG."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    yaw = math.atan2(r10, r00)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[r00 * c + r10 * s, r10 * c - r00 * s, r20], [r01 * c + r11 * s, r11 * c - r01 * s, r21],
                     [r02 * c + r12 * s, r12 * c - r02 * s, r22]])


# LandingBalance's numbers, in the order of the gains array landing_forces reads.
LANDING_GAINS: tuple[str, ...] = ("landing_kp_xy", "landing_kd_xy", "landing_kp_z", "landing_kd_z",
                                  "landing_accel_max_mps2", "landing_kp_rot", "landing_kd_rot",
                                  "landing_torque_weight", "landing_force_max_n", "mass_kg", "gravity_mps2",
                                  "com_height_m")


@njit(cache=True)
def landing_forces(com: np.ndarray, vel: np.ndarray, R: np.ndarray, omega: np.ndarray, feet: np.ndarray,
                   stance: np.ndarray, inertia: np.ndarray, basis: np.ndarray, gains: np.ndarray, A: np.ndarray,
                   b: np.ndarray, maxiter: int, passive: np.ndarray, level_error: np.ndarray,
                   out: np.ndarray) -> int:
    """:class:`jumpcli.control.landing.LandingBalance`'s forces of one tick into ``out`` (4, 3), world, N.

    Args:
        com, vel, R, omega, feet: the measured state (COM (3,), its velocity (3,), the trunk's rotation (3, 3)
            and body rate (3,), the foot points (4, 3)); stance: (4,) bool, at least one True.
        inertia: (3, 3) the nominal body inertia; basis: (3, 4) the friction pyramid's edges (columns).
        gains: (12,) the numbers named by :data:`LANDING_GAINS`.
        A, b: the (6 + 4n, 4n) least-squares system of the n stance feet (force rows, regulariser rows
            filled; the moment rows 3-5 written here) and its right-hand side (6 + 4n,; zeros past 6).
        maxiter: the NNLS's iterations; passive: (4n,) bool, its guess of the active pyramid edges in and its
            answer's out (:func:`nnls`: the last tick's with as many feet down).
        level_error: (3,) the levelling error's log where this answered NO_LOG (the caller's numpy log of
            :func:`level_error_rows`); NaN in its first entry: worked out here.

    Returns:
        OK; NONFINITE (the wrench or the lever arms are not finite); NO_LOG (the levelling error's log is
        undefined: nothing written); NNLS_MAXITER.
    """
    kp_xy, kd_xy, kp_z, kd_z, accel_max = gains[0], gains[1], gains[2], gains[3], gains[4]
    kp, kd, wt, f_max, mass, g, com_height = gains[5], gains[6], gains[7], gains[8], gains[9], gains[10], gains[11]
    cx, cy, cz = com[0], com[1], com[2]
    n = 0
    sx = sy = sz = 0.0
    for k in range(4):
        if stance[k]:
            if n == 0:
                sx, sy, sz = feet[k, 0], feet[k, 1], feet[k, 2]
            else:
                sx, sy, sz = sx + feet[k, 0], sy + feet[k, 1], sz + feet[k, 2]
            n += 1
    gain_xy = kp_xy if n >= 3 else 0.0
    ax = gain_xy * (sx / n - cx) - kd_xy * vel[0]
    ay = gain_xy * (sy / n - cy) - kd_xy * vel[1]
    z_des = sz / n + com_height
    az = _min(kp_z * (z_des - cz) - kd_z * vel[2], accel_max)
    # The trunk levelled at its heading: the rotation error R^T R_des, R_des the yaw of R alone.
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], \
        R[2, 1], R[2, 2]
    yaw = math.atan2(r10, r00)
    c, s = math.cos(yaw), math.sin(yaw)
    err = np.empty(3)
    if not math.isnan(level_error[0]):
        err[0], err[1], err[2] = level_error[0], level_error[1], level_error[2]
    elif not _log_rows(r00 * c + r10 * s, r10 * c - r00 * s, r20, r01 * c + r11 * s, r11 * c - r01 * s, r21,
                       r02 * c + r12 * s, r12 * c - r02 * s, r22, err):
        return NO_LOG
    alx, aly, alz = kp * err[0] - kd * omega[0], kp * err[1] - kd * omega[1], kp * err[2] - kd * omega[2]
    bx = inertia[0, 0] * alx + inertia[0, 1] * aly + inertia[0, 2] * alz
    by = inertia[1, 0] * alx + inertia[1, 1] * aly + inertia[1, 2] * alz
    bz = inertia[2, 0] * alx + inertia[2, 1] * aly + inertia[2, 2] * alz
    b[0], b[1], b[2] = mass * ax, mass * ay, mass * (az + g)
    b[3] = wt * (r00 * bx + r01 * by + r02 * bz)
    b[4] = wt * (r10 * bx + r11 * by + r12 * bz)
    b[5] = wt * (r20 * bx + r21 * by + r22 * bz)
    total = b[0] + b[1] + b[2] + b[3] + b[4] + b[5]
    # Moment of each pyramid edge e of foot k, (p_k - c) x e, weighted, foot-major.
    j = 0
    for k in range(4):
        if not stance[k]:
            continue
        rx, ry, rz = feet[k, 0] - cx, feet[k, 1] - cy, feet[k, 2] - cz
        for e in range(4):
            ex, ey, ez = basis[0, e], basis[1, e], basis[2, e]
            A[3, 4 * j + e] = wt * (ry * ez - rz * ey)
            A[4, 4 * j + e] = wt * (rz * ex - rx * ez)
            A[5, 4 * j + e] = wt * (rx * ey - ry * ex)
            total += A[3, 4 * j + e] + A[4, 4 * j + e] + A[5, 4 * j + e]
        j += 1
    if not math.isfinite(total):
        return NONFINITE
    lam = np.empty(4 * n)
    status = nnls(A, b, maxiter, lam, passive)
    if status != OK:
        return status
    # Each foot's force, its pyramid's edges mixed (the x edges +-mu, the y edges +-mu, all 1 in z).
    mu = basis[0, 0]
    j = 0
    for k in range(4):
        if not stance[k]:
            out[k, 0] = out[k, 1] = out[k, 2] = 0.0
            continue
        l0, l1, l2, l3 = lam[4 * j], lam[4 * j + 1], lam[4 * j + 2], lam[4 * j + 3]
        fx, fy, fz = mu * l0 - mu * l1, mu * l2 - mu * l3, l0 + l1 + l2 + l3
        if fz > f_max:                      # the normal force capped, the force scaled along
            scale = f_max / _max(fz, 1e-9)
            fx, fy, fz = fx * scale, fy * scale, fz * scale
        out[k, 0], out[k, 1], out[k, 2] = fx, fy, fz
        j += 1
    return OK


# ----------------------------------------------------------------------------------------------- flight


@njit(cache=True)
def _exp_into(x: float, y: float, z: float, out: np.ndarray) -> bool:
    """:func:`jumpcli.plan.so3.exp` of the rotation vector (x, y, z) into ``out`` (3, 3), its float arithmetic
    (``_exp_single``); False if the vector is not finite."""
    theta2 = x * x + y * y + z * z
    if not math.isfinite(theta2):
        return False
    theta = math.sqrt(theta2)
    if theta < _SMALL_ANGLE_RAD:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        half_sin = math.sin(0.5 * theta)
        a, b = math.sin(theta) / theta, 2.0 * (half_sin * half_sin) / (theta * theta)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    out[0, 0], out[0, 1], out[0, 2] = 1.0 + b * (-zz - yy), a * -z + b * xy, a * y + b * xz
    out[1, 0], out[1, 1], out[1, 2] = a * z + b * xy, 1.0 + b * (-zz - xx), a * -x + b * yz
    out[2, 0], out[2, 1], out[2, 2] = a * -y + b * xz, a * x + b * yz, 1.0 + b * (-yy - xx)
    return True


@njit(cache=True)
def _leg_inverse(legs: np.ndarray, centres: np.ndarray, out: np.ndarray) -> None:
    """(12,) ``out``: :meth:`jumpcli.robots.kinematics.LegGeometry.inverse`'s joint angles for the foot centres
    (4, 3), trunk frame; ``legs`` (4, 16) its :attr:`~jumpcli.robots.kinematics.LegGeometry.per_leg_table`."""
    for k in range(4):
        ax, ay, az, d, l1, l2, br = legs[k, 0], legs[k, 1], legs[k, 2], legs[k, 3], legs[k, 4], legs[k, 5], legs[k, 6]
        px, py, pz = centres[k, 0] - ax, centres[k, 1] - ay, centres[k, 2] - az
        r2 = py * py + pz * pz
        z_plane = -math.sqrt(_max(r2 - d * d, 0.0))
        q0 = (math.atan2(pz, py) - math.atan2(z_plane, d) + math.pi) % (2.0 * math.pi) - math.pi
        length = math.hypot(px, z_plane)
        length_ok = _min(_max(length, abs(l1 - l2) + 1e-9), l1 + l2 - 1e-9)
        cos_knee = (length_ok * length_ok - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        q2 = br * math.acos(_min(_max(cos_knee, -1.0), 1.0))
        q1 = math.atan2(px, -z_plane) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        out[3 * k] = legs[k, 7] * _min(_max(q0, legs[k, 10]), legs[k, 11])
        out[3 * k + 1] = legs[k, 8] * _min(_max(q1, legs[k, 12]), legs[k, 13])
        out[3 * k + 2] = legs[k, 9] * _min(_max(q2, legs[k, 14]), legs[k, 15])


# FlightPhase's numbers, in the order of the array flight_landing_pose reads.
FLIGHT_NUMBERS: tuple[str, ...] = ("foot_radius_m", "landing_capture_gain", "landing_height_m",
                                   "landing_friction_fraction", "landing_leg_length_m", "gravity_mps2")


@njit(cache=True)
def flight_landing_pose(com: np.ndarray, vel: np.ndarray, R: np.ndarray, feet: np.ndarray, q_joint: np.ndarray,
                        omega_c: np.ndarray, t_td: float, s: float, q_neutral: np.ndarray, legs: np.ndarray,
                        hip_body: np.ndarray, stand_body: np.ndarray, numbers: np.ndarray, out: np.ndarray) -> int:
    """:func:`jumpcli.control.flight.flight_pose`'s blend, for ``flight_level_fraction`` 1 (the legs' frame the
    heading alone): ``out`` (12,) = ``(1 - s) q_neutral + s q_land``, ``q_land`` the legs' inverse of
    :func:`landing_feet_trunk` for the attitude ``R exp(omega_c t_td)`` about :func:`com_in_trunk_now`.

    Args:
        com, vel, R, feet, q_joint: the measured COM (3,), its velocity (3,), the trunk's rotation (3, 3), the
            foot points (4, 3; sphere bottoms), the joint angles (12,).
        omega_c: (3,) the whole robot's angular velocity, body frame; t_td: the time to touchdown, s; s: the
            blend (0-1].
        q_neutral: (12,) the neutral pose; legs: (4, 16) the legs' floats (:func:`_leg_inverse`).
        hip_body, stand_body: (4, 3) the hips and the stand pose's feet (centres) about the COM, body frame.
        numbers: (6,) the values named by :data:`FLIGHT_NUMBERS` (``landing_leg_length_m`` resolved).

    Returns:
        OK, or NONFINITE (a non-finite attitude prediction: nothing written; the caller's numpy path).
    """
    radius, gain, height, margin, cap, g = numbers[0], numbers[1], numbers[2], numbers[3], numbers[4], numbers[5]
    E = np.empty((3, 3))
    if not _exp_into(omega_c[0] * t_td, omega_c[1] * t_td, omega_c[2] * t_td, E):
        return NONFINITE
    R_td = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R_td[i, j] = R[i, 0] * E[0, j] + R[i, 1] * E[1, j] + R[i, 2] * E[2, j]
    # com_in_trunk_now: the feet's trunk-frame centres (forward kinematics) less their COM-relative positions
    # rotated into the trunk frame, averaged.
    com_trunk = np.zeros(3)
    for k in range(4):
        ax, ay, az, lat, l1, l2 = legs[k, 0], legs[k, 1], legs[k, 2], legs[k, 3], legs[k, 4], legs[k, 5]
        q0, q1, q2 = q_joint[3 * k] * legs[k, 7], q_joint[3 * k + 1] * legs[k, 8], q_joint[3 * k + 2] * legs[k, 9]
        q12 = q1 + q2
        x = l1 * math.sin(q1) + l2 * math.sin(q12)
        z = -l1 * math.cos(q1) - l2 * math.cos(q12)
        c, sn = math.cos(q0), math.sin(q0)
        fk = (ax + x, ay + (lat * c - z * sn), az + (lat * sn + z * c))
        rx, ry, rz = feet[k, 0] - com[0], feet[k, 1] - com[1], feet[k, 2] + radius - com[2]
        for j in range(3):
            com_trunk[j] += fk[j] - (rx * R[0, j] + ry * R[1, j] + rz * R[2, j])
    for j in range(3):
        com_trunk[j] /= 4
    # landing_feet_trunk: the legs' frame F is the touchdown heading; M = F^T R_td.
    F = np.empty((3, 3))
    _exp_into(0.0, 0.0, math.atan2(R_td[1, 0], R_td[0, 0]), F)
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = F[0, i] * R_td[0, j] + F[1, i] * R_td[1, j] + F[2, i] * R_td[2, j]
    hips = np.empty((4, 3))
    stand = np.empty((4, 3))
    for k in range(4):
        for i in range(3):
            hips[k, i] = hip_body[k, 0] * M[i, 0] + hip_body[k, 1] * M[i, 1] + hip_body[k, 2] * M[i, 2]
            stand[k, i] = stand_body[k, 0] * M[i, 0] + stand_body[k, 1] * M[i, 1] + (stand_body[k, 2] * 0.0) * M[i, 2]
    capture_s = gain * math.sqrt(height / g)
    vx = F[0, 0] * vel[0] + F[1, 0] * vel[1] + F[2, 0] * vel[2]
    vy = F[0, 1] * vel[0] + F[1, 1] * vel[1] + F[2, 1] * vel[2]
    steps = np.empty(2)
    for axis in range(2):
        c = capture_s * (vx if axis == 0 else vy)
        lo = hi = stand[0, axis]
        for k in range(1, 4):
            lo, hi = _min(lo, stand[k, axis]), _max(hi, stand[k, axis])
        steps[axis] = c - _min(_max(c, margin * lo), margin * hi)
    horiz_max = math.sqrt(_max(cap * cap - height ** 2, 0.0))
    centres = np.empty((4, 3))
    for k in range(4):
        rx = stand[k, 0] + steps[0] - hips[k, 0]
        ry = stand[k, 1] + steps[1] - hips[k, 1]
        rz = -height - hips[k, 2]
        shrink = _min(1.0, horiz_max / _max(math.hypot(rx, ry), 1e-9))
        rx, ry = rx * shrink, ry * shrink
        rz = _max(rz, -math.sqrt(_max(cap * cap - (rx * rx + ry * ry), 0.0)))
        px, py, pz = hips[k, 0] + rx, hips[k, 1] + ry, hips[k, 2] + rz + radius
        for j in range(3):
            centres[k, j] = px * M[0, j] + py * M[1, j] + pz * M[2, j] + com_trunk[j]
    q_land = np.empty(12)
    _leg_inverse(legs, centres, q_land)
    for j in range(12):
        out[j] = (1.0 - s) * q_neutral[j] + s * q_land[j]
    return OK


# ----------------------------------------------------------------------------------------------- the record


@njit(cache=True)
def record_clamped(tau: np.ndarray, limit: np.ndarray, push: np.ndarray, i: int, push_rows: np.ndarray,
                   cmd_rows: np.ndarray, applied_rows: np.ndarray, saturated: np.ndarray) -> int:
    """A rollout's tick ``i`` recorded (:meth:`jumpcli.run.track._Recorder.record_torques`): the push (3,) into
    ``push_rows[i]``, the commanded torques ``tau`` (12,) into ``cmd_rows[i]``, and them clipped to
    ``[-limit, limit]`` (12,; :meth:`jumpcli.sim.simulation.Simulation.clamp_torques`' formula, np.clip's) into
    ``applied_rows[i]``, how many were clipped into ``saturated[i]``. Returns that number, or -1 if a torque is
    not finite (the row left unwritten past it: the caller raises)."""
    for j in range(3):
        push_rows[i, j] = push[j]
    n = 0
    for j in range(12):
        t = tau[j]
        if not math.isfinite(t):
            return -1
        cmd_rows[i, j] = t
        c = _min(_max(t, -limit[j]), limit[j])
        applied_rows[i, j] = c
        if c != t:
            n += 1
    saturated[i] = n
    return n


# ----------------------------------------------------------------------------------------------- tick3


@njit(cache=True)
def _cross_into(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float, out: np.ndarray) -> None:
    """MuJoCo's ``mju_cross`` of (a0, a1, a2) and (b0, b1, b2) into ``out`` (3,), its operations in its order."""
    out[0] = a1 * b2 - a2 * b1
    out[1] = a2 * b0 - a0 * b2
    out[2] = a0 * b1 - a1 * b0


@njit(cache=True)
def _foot_jacobians(cdof: np.ndarray, cdof_dot: np.ndarray, cvel: np.ndarray, subtree_com: np.ndarray,
                    geom_xpos: np.ndarray, foot_radius: float, feet: np.ndarray, dofs: np.ndarray,
                    stance: np.ndarray, jac: np.ndarray, jac_dot: np.ndarray) -> None:
    """MuJoCo's ``mj_jac`` (translation) of each foot's contact point (its sphere's centre ``geom_xpos[geom]``
    less ``foot_radius`` in z) on its body into ``jac[k]`` (3, nv), and for the feet in ``stance`` its
    ``mj_jacDot`` into ``jac_dot[k]`` (the others' rows left as they are), from the data of the last forward pass:
    the dofs' motion axes ``cdof`` and their derivatives ``cdof_dot`` (nv, 6), the bodies' velocities ``cvel``
    (nbody, 6) and subtree COMs (nbody, 3). ``feet`` (4, 3 + L) per foot: its geom, its body, the body's root
    body, then its dof chain from its last dof to the root (MuJoCo's ``dof_parentid`` walk), padded with -1;
    ``dofs`` (nv, 2) per dof: 1 for a ball joint's or a free joint's rotation (whose ``cdof_dot`` MuJoCo forms
    from the body's velocity) else 0, and its body. MuJoCo's own operations in its order (``mj_jac``,
    ``mj_jacDot``, ``mju_transformSpatial``, ``mju_crossMotion``), so the same numbers bit for bit."""
    t1 = np.empty(3)
    t2 = np.empty(3)
    cd = np.empty(6)
    for k in range(feet.shape[0]):
        g, b, root = feet[k, 0], feet[k, 1], feet[k, 2]
        o0 = geom_xpos[g, 0] - subtree_com[root, 0]           # the contact point: x, y of the centre
        o1 = geom_xpos[g, 1] - subtree_com[root, 1]
        o2 = (geom_xpos[g, 2] - foot_radius) - subtree_com[root, 2]
        jac[k, :, :] = 0.0
        for n in range(3, feet.shape[1]):
            i = feet[k, n]
            if i < 0:
                break
            _cross_into(cdof[i, 0], cdof[i, 1], cdof[i, 2], o0, o1, o2, t1)
            jac[k, 0, i] = cdof[i, 3] + t1[0]
            jac[k, 1, i] = cdof[i, 4] + t1[1]
            jac[k, 2, i] = cdof[i, 5] + t1[2]
        if not stance[k]:
            continue
        # The point's velocity (mju_transformSpatial of the body's cvel to the point, no rotation): its linear part.
        _cross_into(o0, o1, o2, cvel[b, 0], cvel[b, 1], cvel[b, 2], t1)
        v0, v1, v2 = cvel[b, 3] - t1[0], cvel[b, 4] - t1[1], cvel[b, 5] - t1[2]
        jac_dot[k, :, :] = 0.0
        for n in range(3, feet.shape[1]):
            i = feet[k, n]
            if i < 0:
                break
            for j in range(6):
                cd[j] = cdof_dot[i, j]
            if dofs[i, 0]:
                # mju_crossMotion(cd, cvel[dof's body], cdof[i])
                w = cvel[dofs[i, 1]]
                v = cdof[i]
                cd[0] = -w[2] * v[1] + w[1] * v[2]
                cd[1] = w[2] * v[0] - w[0] * v[2]
                cd[2] = -w[1] * v[0] + w[0] * v[1]
                cd[3] = -w[2] * v[4] + w[1] * v[5]
                cd[4] = w[2] * v[3] - w[0] * v[5]
                cd[5] = -w[1] * v[3] + w[0] * v[4]
                cd[3] += -w[5] * v[1] + w[4] * v[2]
                cd[4] += w[5] * v[0] - w[3] * v[2]
                cd[5] += -w[4] * v[0] + w[3] * v[1]
            _cross_into(cd[0], cd[1], cd[2], o0, o1, o2, t1)
            _cross_into(cdof[i, 0], cdof[i, 1], cdof[i, 2], v0, v1, v2, t2)
            jac_dot[k, 0, i] += cd[3] + t1[0] + t2[0]
            jac_dot[k, 1, i] += cd[4] + t1[1] + t2[1]
            jac_dot[k, 2, i] += cd[5] + t1[2] + t2[2]


# The VBOC's per-sample table (vboc_sample_table): one row of floats per plan sample, so that a tick passes the
# table and the sample to one kernel instead of six rows (each argument of a compiled call costs ~0.17 us, each
# numpy row ~0.2 us). Its columns: [start, stop) of each part.
_ROW_OFFSET, _ROW_R_D_T, _ROW_BTP, _ROW_F_D = (0, 24), (24, 33), (33, 321), (321, 333)
_ROW_LU_STANCE, _ROW_LU_SWING, _ROW_LO_Z, _ROW_HI_Z = (333, 389), (389, 445), (445, 449), (449, 453)
# The VBOC's constants (vboc_constants): the legs' table (4, 16), 1 / the torque limits (12,), the feet's radius,
# the solver's infinity.
_CONST_LEGS, _CONST_INV_LIMIT, _CONST_RADIUS, _CONST_INFTY = (0, 64), (64, 76), 76, 77


def vboc_sample_table(offset: np.ndarray, R_d_T: np.ndarray, BtP: np.ndarray, f_d: np.ndarray, lu_stance: np.ndarray,
                      lu_swing: np.ndarray, lo_z: np.ndarray, hi_z: np.ndarray) -> np.ndarray:
    """(M+1, 453) the VBOC's per-sample tables side by side (:func:`vboc_sample_qp_data`, :func:`vboc_sample_clip`):
    the error state's plan part (M+1, 24), ``R_d^T`` (M+1, 3, 3), ``B^T P / h`` (M+1, 12, 24), the planned forces
    (M+1, 4, 3), the cone rows' bounds in stance and in swing (M+1, 2, 4, 7) each, the normal band (M+1, 4) each."""
    n = len(offset)
    parts = (offset, R_d_T, BtP, f_d, lu_stance, lu_swing, lo_z, hi_z)
    table = np.ascontiguousarray(np.concatenate([np.asarray(a, dtype=float).reshape(n, -1) for a in parts], axis=1))
    assert table.shape[1] == _ROW_HI_Z[1]
    table.flags.writeable = False
    return table


def vboc_constants(legs: np.ndarray, inv_torque_limit: np.ndarray, radius: float, infty: float) -> np.ndarray:
    """(78,) the VBOC's constants in one array (:func:`vboc_sample_qp_data`): the legs' per-leg table (4, 16),
    1 / the motors' limits (12,), the feet's radius [m], the solver's infinity."""
    out = np.concatenate([np.asarray(legs, dtype=float).reshape(64), np.asarray(inv_torque_limit, dtype=float),
                          [float(radius), float(infty)]])
    out.flags.writeable = False
    return out


@njit(cache=True)
def vboc_sample_qp_data(k: int, table: np.ndarray, consts: np.ndarray, A_index: np.ndarray, p: np.ndarray,
                        R: np.ndarray, v: np.ndarray, w: np.ndarray, feet: np.ndarray, stance: np.ndarray,
                        q_joint: np.ndarray, R_trunk: np.ndarray, torque_rows: bool, A_flat: np.ndarray,
                        s_out: np.ndarray, q_out: np.ndarray, lu_out: np.ndarray) -> int:
    """:func:`vboc_qp_data` at plan sample ``k`` of the VBOC's :func:`vboc_sample_table` ``table``, with its
    :func:`vboc_constants` ``consts``: the same arguments otherwise, the same numbers."""
    row = table[k]
    return vboc_qp_data(p, R, v, w, feet, row[_ROW_OFFSET[0]:_ROW_OFFSET[1]],
                        row[_ROW_R_D_T[0]:_ROW_R_D_T[1]].reshape((3, 3)), row[_ROW_BTP[0]:_ROW_BTP[1]].reshape((12, 24)),
                        row[_ROW_F_D[0]:_ROW_F_D[1]].reshape((4, 3)), stance,
                        row[_ROW_LU_STANCE[0]:_ROW_LU_STANCE[1]].reshape((2, 4, 7)),
                        row[_ROW_LU_SWING[0]:_ROW_LU_SWING[1]].reshape((2, 4, 7)), q_joint, R_trunk,
                        consts[_CONST_LEGS[0]:_CONST_LEGS[1]].reshape((4, 16)), consts[_CONST_RADIUS],
                        consts[_CONST_INV_LIMIT[0]:_CONST_INV_LIMIT[1]], torque_rows, consts[_CONST_INFTY], A_flat,
                        A_index, s_out, q_out, lu_out)


@njit(cache=True)
def vboc_sample_clip(k: int, table: np.ndarray, du: np.ndarray, stance: np.ndarray, mu: float, out: np.ndarray) -> None:
    """:func:`vboc_clip` at plan sample ``k`` of the VBOC's :func:`vboc_sample_table` ``table``: the same numbers."""
    row = table[k]
    vboc_clip(du, row[_ROW_F_D[0]:_ROW_F_D[1]].reshape((4, 3)), row[_ROW_LO_Z[0]:_ROW_LO_Z[1]],
              row[_ROW_HI_Z[0]:_ROW_HI_Z[1]], stance, mu, out)
# ----------------------------------------------------------------------------------------------- gaitrtf2
# The run-up gait's condensed MPC (jumpcli.control.gait.ConvexMPC, solver "daqp"): the QP's data from the
# structure of G instead of a (12 N, 3 n) matrix and its Gram product (numpy's syrk), and the answer unpacked.
# The same QP; H and f summed in another order (rounding-level: see ConvexMPC's docstring).


@njit(cache=True)
def gait_qp_data(x0: np.ndarray, R: np.ndarray, inertia_body: np.ndarray, x_ref: np.ndarray, lever: np.ndarray,
                 steps: np.ndarray, feet: np.ndarray, dt: float, gravity: float, force_scale: float,
                 v_per_force: float, q: np.ndarray, r_weight: float, sp: np.ndarray, sv: np.ndarray,
                 lag_pos: np.ndarray, lag_vel: np.ndarray, f_ref: np.ndarray, x_free: np.ndarray, bw: np.ndarray,
                 cw: np.ndarray, H: np.ndarray, f: np.ndarray) -> bool:
    """The condensed QP ``min 1/2 U^T H U + f^T U`` of :class:`jumpcli.control.gait.ConvexMPC` (its docstring's
    notation) for ``n = len(steps)`` stance foot-steps, into ``H`` (3 n, 3 n) and ``f`` (3 n,); the forces-off
    response into ``x_free`` (N, 12); per variable the change of ``w`` it makes over its step into ``bw`` (3 n, 3)
    and ``Rz(yaw)^T`` of it into ``cw`` (3 n, 3), for :func:`gait_qp_answer`.

    Inputs: ``x0`` (12,) the state, ``R`` (3, 3) the attitude, ``inertia_body`` (3, 3), ``x_ref`` (N, 12),
    ``lever`` (N, 4, 3) m; ``gravity`` m/s^2 (down); ``steps``, ``feet`` (n,) each variable triple's step and
    foot; ``q`` (12,) the state weights; ``sp``, ``sv`` (N, N) the Gram tables of the lags
    (``sum_k lag[k, i] lag[k, j]``) and ``lag_pos``, ``lag_vel`` (N, N) themselves; ``f_ref`` (3 n,) the
    regulariser's part of f. G is never formed: a variable's
    column is ``lag_pos[k, j] Rz^T bw`` (Theta), ``v_per_force lag_pos[k, j] e_axis`` (p), ``lag_vel[k, j] bw`` (w),
    ``v_per_force lag_vel[k, j] e_axis`` (v) in x_{k+1}'s rows, so ``G^T Q G`` is the lag tables times 3-vector
    products. False when the world inertia is singular or a result not finite."""
    N = x_ref.shape[0]
    n = steps.shape[0]
    nv = 3 * n
    # The world inertia R I R^T and its inverse (adjugate over the determinant).
    M = np.empty((3, 3))
    T = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            T[i, j] = R[i, 0] * inertia_body[0, j] + R[i, 1] * inertia_body[1, j] + R[i, 2] * inertia_body[2, j]
    for i in range(3):
        for j in range(3):
            M[i, j] = T[i, 0] * R[j, 0] + T[i, 1] * R[j, 1] + T[i, 2] * R[j, 2]
    det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
           + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    if not (math.isfinite(det) and det != 0.0):
        return False
    inv = np.empty((3, 3))
    inv[0, 0] = (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]) / det
    inv[0, 1] = (M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]) / det
    inv[0, 2] = (M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]) / det
    inv[1, 0] = (M[1, 2] * M[2, 0] - M[1, 0] * M[2, 2]) / det
    inv[1, 1] = (M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]) / det
    inv[1, 2] = (M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]) / det
    inv[2, 0] = (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]) / det
    inv[2, 1] = (M[0, 1] * M[2, 0] - M[0, 0] * M[2, 1]) / det
    inv[2, 2] = (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]) / det
    c, s = math.cos(x0[2]), math.sin(x0[2])
    # Rz(yaw)^T = [[c, s, 0], [-s, c, 0], [0, 0, 1]].
    wx, wy, wz = x0[6], x0[7], x0[8]
    rw0, rw1, rw2 = c * wx + s * wy, -s * wx + c * wy, wz
    for k in range(N):
        k1 = (k + 1.0) * dt
        x_free[k, 0] = x0[0] + k1 * rw0
        x_free[k, 1] = x0[1] + k1 * rw1
        x_free[k, 2] = x0[2] + k1 * rw2
        x_free[k, 3] = x0[3] + k1 * x0[9]
        x_free[k, 4] = x0[4] + k1 * x0[10]
        x_free[k, 5] = x0[5] + k1 * x0[11] - (0.5 * k1 * k1) * gravity
        for i in range(6, 11):
            x_free[k, i] = x0[i]
        x_free[k, 11] = x0[11] - k1 * gravity
    # Per variable: bw = dt s I_w^-1 (r x e_axis), cw = Rz^T bw.
    ds = dt * force_scale
    for a in range(n):
        r0, r1, r2 = lever[steps[a], feet[a], 0], lever[steps[a], feet[a], 1], lever[steps[a], feet[a], 2]
        for ax in range(3):
            # r x e_x = (0, r2, -r1); r x e_y = (-r2, 0, r0); r x e_z = (r1, -r0, 0).
            if ax == 0:
                h0, h1, h2 = 0.0, r2, -r1
            elif ax == 1:
                h0, h1, h2 = -r2, 0.0, r0
            else:
                h0, h1, h2 = r1, -r0, 0.0
            col = 3 * a + ax
            for i in range(3):
                bw[col, i] = ds * (inv[i, 0] * h0 + inv[i, 1] * h1 + inv[i, 2] * h2)
            cw[col, 0] = c * bw[col, 0] + s * bw[col, 1]
            cw[col, 1] = -s * bw[col, 0] + c * bw[col, 1]
            cw[col, 2] = bw[col, 2]
    # H = 2 (G^T Q G + r s^2 I).
    vv = v_per_force * v_per_force
    for a in range(nv):
        ja, axa = steps[a // 3], a % 3
        for b in range(a, nv):
            jb, axb = steps[b // 3], b % 3
            th = q[0] * cw[a, 0] * cw[b, 0] + q[1] * cw[a, 1] * cw[b, 1] + q[2] * cw[a, 2] * cw[b, 2]
            om = q[6] * bw[a, 0] * bw[b, 0] + q[7] * bw[a, 1] * bw[b, 1] + q[8] * bw[a, 2] * bw[b, 2]
            if axa == axb:
                th += vv * q[3 + axa]
                om += vv * q[9 + axa]
            h = 2.0 * (sp[ja, jb] * th + sv[ja, jb] * om)
            if a == b:
                h += 2.0 * r_weight * force_scale * force_scale
            H[a, b] = h
            H[b, a] = h
    # f = 2 G^T Q (X_free - X_ref) - f_ref: per step j the lag-weighted sums of the weighted errors first.
    e_pos = np.zeros((N, 6))      # Theta, p rows, with lag_pos
    e_vel = np.zeros((N, 6))      # w, v rows, with lag_vel
    for k in range(N):
        for j in range(k + 1):
            lp, lv = lag_pos[k, j], lag_vel[k, j]
            for i in range(6):
                e_pos[j, i] += lp * (q[i] * (x_free[k, i] - x_ref[k, i]))
                e_vel[j, i] += lv * (q[6 + i] * (x_free[k, 6 + i] - x_ref[k, 6 + i]))
    for a in range(nv):
        j, ax = steps[a // 3], a % 3
        g = (cw[a, 0] * e_pos[j, 0] + cw[a, 1] * e_pos[j, 1] + cw[a, 2] * e_pos[j, 2]
             + v_per_force * e_pos[j, 3 + ax]
             + bw[a, 0] * e_vel[j, 0] + bw[a, 1] * e_vel[j, 1] + bw[a, 2] * e_vel[j, 2]
             + v_per_force * e_vel[j, 3 + ax])
        f[a] = 2.0 * g - f_ref[a]
        if not math.isfinite(f[a]):
            return False
    return True


@njit(cache=True)
def gait_qp_answer(x: np.ndarray, steps: np.ndarray, feet: np.ndarray, force_scale: float, v_per_force: float,
                   lag_pos: np.ndarray, lag_vel: np.ndarray, bw: np.ndarray, cw: np.ndarray, mu: float,
                   f_min: float, f_max: float, x_free: np.ndarray, forces: np.ndarray, states: np.ndarray) -> None:
    """DAQP's answer ``x`` (3 n,) of :func:`gait_qp_data`'s QP unpacked: the forces (N, 4, 3), N, into ``forces``
    (zeros first; then each stance foot's f_z into its bounds and f_x, f_y into the pyramid:
    :meth:`jumpcli.control.gait.ConvexMPC.clip_to_constraints`' formula), the predicted states
    ``X_free + G x`` (N, 12) into ``states``."""
    N = x_free.shape[0]
    n = steps.shape[0]
    forces[:] = 0.0
    for a in range(n):
        fz = _min(_max(force_scale * x[3 * a + 2], f_min), f_max)
        lim = mu * fz
        forces[steps[a], feet[a], 0] = _min(_max(force_scale * x[3 * a], -lim), lim)
        forces[steps[a], feet[a], 1] = _min(_max(force_scale * x[3 * a + 1], -lim), lim)
        forces[steps[a], feet[a], 2] = fz
    for k in range(N):
        for i in range(12):
            states[k, i] = x_free[k, i]
        for a in range(3 * n):
            j = steps[a // 3]
            if j > k:
                continue
            lp, lv, xa, ax = lag_pos[k, j], lag_vel[k, j], x[a], a % 3
            for i in range(3):
                states[k, i] += lp * cw[a, i] * xa
                states[k, 6 + i] += lv * bw[a, i] * xa
            states[k, 3 + ax] += v_per_force * lp * xa
            states[k, 9 + ax] += v_per_force * lv * xa


@njit(cache=True)
def _smooth_into(s: float, out: np.ndarray) -> None:
    """The cubic smoothstep ``b(s) = 3 s^2 - 2 s^3`` of ``s`` clamped to [0, 1] and its derivative into ``out``."""
    s = _min(_max(s, 0.0), 1.0)
    out[0] = s * s * (3.0 - 2.0 * s)
    out[1] = 6.0 * s * (1.0 - s)


# gait_feet's constants (FEET_NUMBERS, one array per controller) and per-tick numbers (FEET_TICK).
FEET_NUMBERS: tuple[str, ...] = ("late_touchdown_s", "early_touchdown_fraction", "stance_s", "swing_s",
                                 "raibert_gain_s", "raibert_max_m", "swing_height_m", "touchdown_probe_mps")
FEET_TICK: tuple[str, ...] = ("t", "px", "py", "vx", "vy", "vx_ref", "vy_ref")


@njit(cache=True)
def gait_feet(tick: np.ndarray, numbers: np.ndarray, walking: bool, sched: np.ndarray, prev_sched: np.ndarray,
              frac: np.ndarray, contact: np.ndarray, prev_stance: np.ndarray, feet: np.ndarray, neutral: np.ndarray,
              latched: np.ndarray, stance_start_t: np.ndarray, swing_start: np.ndarray, stance: np.ndarray,
              late: np.ndarray, touchdown: np.ndarray, targets: np.ndarray, vel_des: np.ndarray) -> None:
    """The feet's part of a gait tick (:meth:`jumpcli.control.gait.LocomotionController.command`, its rules and
    arithmetic in its order).

    ``tick`` (7,): :data:`FEET_TICK` (time, s; COM x, y, m; velocity x, y and the commanded one, m/s, world);
    ``numbers`` (8,): :data:`FEET_NUMBERS`. Per foot (4,): the clock's ``sched`` (bool) and ``frac`` (fraction of
    the stance or swing done) now, ``prev_sched`` and ``prev_stance`` (bool) of the last tick, the measured
    ``contact`` (bool); ``feet`` (4, 3) the contact points, ``neutral`` (4, 2) the neutral footholds' world
    offsets from the COM, m. Carried between ticks, updated here: ``latched`` (4,) bool, ``stance_start_t``
    (4,) s, ``swing_start`` (4, 3) m (each foot's last liftoff point). Out: ``stance``, ``late`` (4,) bool (a
    scheduled foot not down yet), ``touchdown`` (4, 3) the Raibert touchdown point of each foot's current or next
    swing (at its liftoff height), ``targets`` and ``vel_des`` (4, 3) the feet's targets and their velocities
    (a stance foot: where it is, at rest; a late one reaching down at the probe speed; a swinging one a smoothstep
    in x, y from its liftoff point to its touchdown point and up to the swing height above the higher of the two
    and down in z).
    """
    t, px, py, vx, vy, vx_ref, vy_ref = tick[0], tick[1], tick[2], tick[3], tick[4], tick[5], tick[6]
    late_s, early, stance_s, swing_s = numbers[0], numbers[1], numbers[2], numbers[3]
    gain, lim, height, probe = numbers[4], numbers[5], numbers[6], numbers[7]
    # Stance or swing per foot: the clock, corrected by the measured contact.
    for k in range(4):
        if sched[k] and not prev_sched[k]:
            stance_start_t[k] = t
        elif not sched[k] and prev_sched[k]:
            latched[k] = False
        stance[k] = False
        late[k] = False
        if sched[k]:
            if latched[k] or contact[k] or not walking or t - stance_start_t[k] >= late_s:
                latched[k] = True
                stance[k] = True
            else:
                late[k] = True           # scheduled down but not down yet: keep reaching
        elif frac[k] >= early and (contact[k] or latched[k]):
            latched[k] = True            # down before its time: stance for the rest of the swing
            stance[k] = True
        if prev_stance[k] and not stance[k]:
            for i in range(3):
                swing_start[k, i] = feet[k, i]
    # Touchdown points (Raibert with velocity feedback), flat ground: at the height the foot lifted off from.
    rx = _min(_max(0.5 * stance_s * vx + gain * (vx - vx_ref), -lim), lim)
    ry = _min(_max(0.5 * stance_s * vy + gain * (vy - vy_ref), -lim), lim)
    for k in range(4):
        if late[k]:
            t_rem = 0.0
        elif sched[k]:
            t_rem = (1.0 - frac[k]) * stance_s + swing_s
        else:
            t_rem = (1.0 - frac[k]) * swing_s
        touchdown[k, 0] = px + neutral[k, 0] + vx_ref * t_rem + rx
        touchdown[k, 1] = py + neutral[k, 1] + vy_ref * t_rem + ry
        touchdown[k, 2] = swing_start[k, 2]
    # Targets.
    b = np.empty(2)
    bz = np.empty(2)
    for k in range(4):
        for i in range(3):
            targets[k, i] = feet[k, i]
            vel_des[k, i] = 0.0
        if stance[k]:
            continue
        x1, y1, z1 = touchdown[k, 0], touchdown[k, 1], touchdown[k, 2]
        if late[k]:
            vz = -probe
            targets[k, 0], targets[k, 1], targets[k, 2] = x1, y1, z1 + vz * (t - stance_start_t[k])
            vel_des[k, 2] = vz
            continue
        x0, y0, z0 = swing_start[k, 0], swing_start[k, 1], swing_start[k, 2]
        s = frac[k]
        _smooth_into(s, b)
        top = _max(z0, z1) + height
        if s < 0.5:
            _smooth_into(2.0 * s, bz)
            z, vz = z0 + (top - z0) * bz[0], (top - z0) * bz[1] * 2.0 / swing_s
        else:
            _smooth_into(2.0 * s - 1.0, bz)
            z, vz = top + (z1 - top) * bz[0], (z1 - top) * bz[1] * 2.0 / swing_s
        targets[k, 0], targets[k, 1], targets[k, 2] = x0 + (x1 - x0) * b[0], y0 + (y1 - y0) * b[0], z
        vel_des[k, 0] = (x1 - x0) * b[1] / swing_s
        vel_des[k, 1] = (y1 - y0) * b[1] / swing_s
        vel_des[k, 2] = vz


@njit(cache=True)
def gait_leg_torques(bias: np.ndarray, legs: np.ndarray, forces: np.ndarray, stance: np.ndarray, feet: np.ndarray,
                     v_trunk: np.ndarray, trunk_pos: np.ndarray, w_world: np.ndarray, qd: np.ndarray,
                     targets: np.ndarray, vel_des: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                     tau: np.ndarray) -> None:
    """(12,) torques into ``tau`` of the gait's legs (:meth:`jumpcli.control.gait.LocomotionController._torques`,
    "jacobian-transpose" and "cartesian"): a stance leg ``bias - J^T f``, a swing leg ``bias + J^T (kp (p_des - p)
    + kd (v_des - v))`` with the foot's world velocity ``v_trunk + w x (p - trunk_pos) + J qd``. ``legs`` (4, 3, 3)
    each foot's Jacobian on its own leg's joints, world; ``forces``, ``feet``, ``targets``, ``vel_des`` (4, 3);
    ``stance`` (4,) bool; ``kp``, ``kd`` (3,) world x, y, z gains; ``qd`` (12,) joint rates."""
    wx, wy, wz = w_world[0], w_world[1], w_world[2]
    for k in range(4):
        J = legs[k]
        if stance[k]:
            for j in range(3):
                tau[3 * k + j] = bias[3 * k + j] - (J[0, j] * forces[k, 0] + J[1, j] * forces[k, 1]
                                                    + J[2, j] * forces[k, 2])
            continue
        rx, ry, rz = feet[k, 0] - trunk_pos[0], feet[k, 1] - trunk_pos[1], feet[k, 2] - trunk_pos[2]
        vp0 = v_trunk[0] + (wy * rz - wz * ry)
        vp1 = v_trunk[1] + (wz * rx - wx * rz)
        vp2 = v_trunk[2] + (wx * ry - wy * rx)
        q0, q1, q2 = qd[3 * k], qd[3 * k + 1], qd[3 * k + 2]
        v0 = vp0 + (J[0, 0] * q0 + J[0, 1] * q1 + J[0, 2] * q2)
        v1 = vp1 + (J[1, 0] * q0 + J[1, 1] * q1 + J[1, 2] * q2)
        v2 = vp2 + (J[2, 0] * q0 + J[2, 1] * q1 + J[2, 2] * q2)
        f0 = kp[0] * (targets[k, 0] - feet[k, 0]) + kd[0] * (vel_des[k, 0] - v0)
        f1 = kp[1] * (targets[k, 1] - feet[k, 1]) + kd[1] * (vel_des[k, 1] - v1)
        f2 = kp[2] * (targets[k, 2] - feet[k, 2]) + kd[2] * (vel_des[k, 2] - v2)
        for j in range(3):
            tau[3 * k + j] = bias[3 * k + j] + (J[0, j] * f0 + J[1, j] * f1 + J[2, j] * f2)


@njit(cache=True)
def gait_mpc_setup(t: float, gait_start: float, period: float, duty: float, offsets: np.ndarray, dt: float,
                   stance: np.ndarray, feet: np.ndarray, touchdown: np.ndarray, p: np.ndarray, vx: float, vy: float,
                   px_des: float, py_des: float, yaw_ref: float, z_ref: float, x_ref: np.ndarray, sched: np.ndarray,
                   lever: np.ndarray) -> None:
    """The gait's QP of this tick (:func:`gait_tick_feet` calls it; its arithmetic in its order): the reference
    ``x_ref`` (N, 12; level, heading ``yaw_ref``, the integrated position from ``(px_des, py_des)`` at
    ``(vx, vy)``, height ``z_ref``), the schedule ``sched`` (N, 4; the stance now, then
    the clock's at each step's middle) and the lever arms ``lever`` (N, 4, 3) from the COM the reference
    predicts at each step's middle to the feet (a stance foot where it is until the schedule lifts it, its next
    stance at ``touchdown``, any later one a stride ``(vx, vy) period`` further)."""
    N = x_ref.shape[0]
    for j in range(N):
        step = (j + 1) * dt
        for i in range(12):
            x_ref[j, i] = 0.0
        x_ref[j, 2] = yaw_ref
        x_ref[j, 3] = px_des + vx * step
        x_ref[j, 4] = py_des + vy * step
        x_ref[j, 5] = z_ref
        x_ref[j, 9] = vx
        x_ref[j, 10] = vy
    for k in range(4):
        sched[0, k] = stance[k]
    for j in range(1, N):
        rel = (t + (j + 0.5) * dt - gait_start) / period
        if rel < 0.0:
            for k in range(4):
                sched[j, k] = True
        else:
            ph = rel % 1.0
            for k in range(4):
                sched[j, k] = (ph - offsets[k]) % 1.0 < duty
    stride_x, stride_y = vx * period, vy * period
    for k in range(4):
        if stance[k]:
            q0, q1, q2 = feet[k, 0], feet[k, 1], feet[k, 2]
        else:
            q0, q1, q2 = touchdown[k, 0], touchdown[k, 1], touchdown[k, 2]
        lifted = not stance[k]
        for j in range(N):
            if j > 0 and sched[j - 1, k] and not sched[j, k]:      # a liftoff within the horizon
                if lifted:
                    q0, q1 = q0 + stride_x, q1 + stride_y
                else:
                    lifted = True
                    q0, q1, q2 = touchdown[k, 0], touchdown[k, 1], touchdown[k, 2]
            lever[j, k, 0] = q0 - (p[0] + vx * (j + 0.5) * dt)
            lever[j, k, 1] = q1 - (p[1] + vy * (j + 0.5) * dt)
            lever[j, k, 2] = q2 - z_ref


@njit(cache=True)
def saturated_joints(tau: np.ndarray, limit: np.ndarray) -> int:
    """How many of the torques ``tau`` (12,) :meth:`jumpcli.sim.simulation.Simulation.clamp_torques` clips to
    ``[-limit, limit]`` (its formula), or -1 if one is not finite (the caller lets ``clamp_torques`` raise)."""
    n = 0
    for j in range(tau.shape[0]):
        t = tau[j]
        if not math.isfinite(t):
            return -1
        if _min(_max(t, -limit[j]), limit[j]) != t:
            n += 1
    return n
# ----------------------------------------------------------------------------------------------- rtf3


@njit(cache=True)
def foot_forces_joint_torques(cdof: np.ndarray, subtree_com: np.ndarray, geom_xpos: np.ndarray,
                              foot_geom: np.ndarray, foot_root: np.ndarray, foot_radius_m: float,
                              leg_dofs: np.ndarray, forces: np.ndarray, out: np.ndarray) -> None:
    """:meth:`jumpcli.sim.simulation.Simulation.foot_forces_joint_torques` from MuJoCo's data, into ``out`` (12,):
    per foot k the generalised force ``J_k^T f_k`` of the force ``forces[k]`` (world, N) at its contact point
    on its leg's joints (3 k .. 3 k + 2), N m. The tables: :meth:`Simulation.foot_jacobian_tables`.

    MuJoCo's arithmetic, operation by operation (``mj_applyFT``: ``mj_jac``'s column ``cdof_lin + cdof_ang x
    (point - subtree_com[root])``, then ``mju_mulMatTVec``'s sum over the force's non-zero components added to
    zero): the same numbers. A joint off the foot's chain (``leg_dofs`` -1) has a zero column."""
    for k in range(4):
        g = foot_geom[k]
        r = foot_root[k]
        # The contact point (the sphere's bottom: its centre less (0, 0, radius)) less the root's subtree COM.
        ox = (geom_xpos[g, 0] - 0.0) - subtree_com[r, 0]
        oy = (geom_xpos[g, 1] - 0.0) - subtree_com[r, 1]
        oz = (geom_xpos[g, 2] - foot_radius_m) - subtree_com[r, 2]
        f0, f1, f2 = forces[k, 0], forces[k, 1], forces[k, 2]
        for j in range(3):
            i = leg_dofs[k, j]
            res = 0.0
            if i >= 0:
                a0, a1, a2 = cdof[i, 0], cdof[i, 1], cdof[i, 2]
                j0 = cdof[i, 3] + (a1 * oz - a2 * oy)
                j1 = cdof[i, 4] + (a2 * ox - a0 * oz)
                j2 = cdof[i, 5] + (a0 * oy - a1 * ox)
                if f0 != 0.0:
                    res += j0 * f0
                if f1 != 0.0:
                    res += j1 * f1
                if f2 != 0.0:
                    res += j2 * f2
            out[3 * k + j] = 0.0 + res


# ----------------------------------------------------------------------------------------------- kneeland


@njit(cache=True)
def knees_sweep(com_world_m: np.ndarray, vel_world_mps: np.ndarray, gravity_mps2: float, fractions: np.ndarray,
                t_td_s: float, R_world_body: np.ndarray, omega_body_radps: np.ndarray, knees_trunk_m: np.ndarray,
                com_in_trunk_m: np.ndarray, boxes: np.ndarray, margin_m: float, out: np.ndarray) -> None:
    """:func:`jumpcli.control.flight.knees_clear_of_edges`' test, into ``out`` (n_legs,) bool: whether each knee
    ``knees_trunk_m`` (n_legs, 3), trunk frame, passes less than ``margin_m`` above one of ``boxes`` (n_boxes, 5:
    x min, x max, y min, y max, top z; world, m) over the rest of the flight, at the instants ``fractions`` (n,)
    of ``t_td_s``: the COM from ``com_world_m`` at ``vel_world_mps`` under gravity, the trunk from
    ``R_world_body`` turning at ``omega_body_radps`` (body frame) about its fixed axis (Rodrigues' formula)."""
    rate = math.sqrt(omega_body_radps[0] ** 2 + omega_body_radps[1] ** 2 + omega_body_radps[2] ** 2)
    ux, uy, uz = 0.0, 0.0, 0.0
    if rate > 1e-9:
        ux, uy, uz = omega_body_radps[0] / rate, omega_body_radps[1] / rate, omega_body_radps[2] / rate
    rel = np.empty(3)
    turned = np.empty(3)
    for leg in range(knees_trunk_m.shape[0]):
        out[leg] = False
        for j in range(3):
            rel[j] = knees_trunk_m[leg, j] - com_in_trunk_m[j]
        for n in range(fractions.shape[0]):
            t = t_td_s * fractions[n]
            # The knee turned with the trunk: rel + sin(a) u x rel + (1 - cos(a)) u x (u x rel), then into the world.
            a = rate * t
            sa, ca = math.sin(a), 1.0 - math.cos(a)
            cx, cy, cz = uy * rel[2] - uz * rel[1], uz * rel[0] - ux * rel[2], ux * rel[1] - uy * rel[0]
            ccx, ccy, ccz = uy * cz - uz * cy, uz * cx - ux * cz, ux * cy - uy * cx
            turned[0] = rel[0] + sa * cx + ca * ccx
            turned[1] = rel[1] + sa * cy + ca * ccy
            turned[2] = rel[2] + sa * cz + ca * ccz
            x = com_world_m[0] + vel_world_mps[0] * t
            y = com_world_m[1] + vel_world_mps[1] * t
            z = com_world_m[2] + vel_world_mps[2] * t - 0.5 * gravity_mps2 * t * t
            for j in range(3):
                x += R_world_body[0, j] * turned[j]
                y += R_world_body[1, j] * turned[j]
                z += R_world_body[2, j] * turned[j]
            for b in range(boxes.shape[0]):
                if boxes[b, 0] <= x <= boxes[b, 1] and boxes[b, 2] <= y <= boxes[b, 3] and z < boxes[b, 4] + margin_m:
                    out[leg] = True
            if out[leg]:
                break


# ----------------------------------------------------------------------------------------------- tick4


@njit(cache=True)
def exp_scaled_into(w: np.ndarray, dt: float, out: np.ndarray) -> bool:
    """:func:`jumpcli.plan.so3.exp` of the rotation vector ``w dt`` (``w`` (3,) times the scalar ``dt``, entry by
    entry as numpy multiplies them) into ``out`` (3, 3), by :func:`_exp_into` (its float arithmetic): the whole
    robot's attitude step of a tracking tick (:class:`jumpcli.run.track._WholeRobotAttitude`). False, ``out``
    untouched, if the vector is not finite."""
    return _exp_into(w[0] * dt, w[1] * dt, w[2] * dt, out)


# ----------------------------------------------------------------------------------------------- rtf5


@njit(cache=True)
def landing_stance_torques(com: np.ndarray, vel: np.ndarray, R: np.ndarray, omega: np.ndarray, feet: np.ndarray,
                           stance: np.ndarray, inertia: np.ndarray, basis: np.ndarray, gains: np.ndarray,
                           A: np.ndarray, b: np.ndarray, maxiter: int, passive: np.ndarray, level_error: np.ndarray,
                           forces: np.ndarray, tables: tuple, bias: np.ndarray, qd: np.ndarray, kd: float,
                           jtf: np.ndarray, tau: np.ndarray) -> int:
    """The landing's stance torques of one tick (:meth:`jumpcli.control.landing.LandingPhase.torques`) in one call:
    :func:`landing_forces` into ``forces`` (4, 3), then ``tau`` (12,) ``= (bias - J^T f) - kd qd``, N m, with
    :func:`foot_forces_joint_torques`' ``J^T f`` (into ``jtf`` (12,); ``tables`` its seven tables, in its order),
    ``bias`` the joints' gravity and Coriolis torques, ``qd`` their velocities and ``kd`` the stance damping:
    numpy's operations of before, in its order. Answers :func:`landing_forces`' status; ``tau`` written only on OK."""
    status = landing_forces(com, vel, R, omega, feet, stance, inertia, basis, gains, A, b, maxiter, passive,
                            level_error, forces)
    if status != OK:
        return status
    cdof, subtree_com, geom_xpos, foot_geom, foot_root, foot_radius_m, leg_dofs = tables
    foot_forces_joint_torques(cdof, subtree_com, geom_xpos, foot_geom, foot_root, foot_radius_m, leg_dofs, forces, jtf)
    for j in range(12):
        tau[j] = (bias[j] - jtf[j]) - kd * qd[j]
    return OK


# ----------------------------------------------------------------------------------------------- tick6


@njit(cache=True)
def _centroidal_omega(ones_tree: np.ndarray, cinert_tree: np.ndarray, angmom: np.ndarray,
                      R_trunk: np.ndarray) -> np.ndarray:
    """:meth:`jumpcli.sim.simulation.Simulation.centroidal_angular_velocity_body`'s arithmetic in its order: the
    composite inertia as BLAS's ``dgemv`` of ``ones_tree`` (nb,) and ``cinert_tree`` (nb, 10) (``np.dot``, as
    numpy's), its 3 x 3 solve of the angular momentum ``angmom`` (3,) by cofactors, then ``R_trunk^T`` (3, 3)."""
    c = np.dot(ones_tree, cinert_tree)
    xx, yy, zz, xy, xz, yz = c[0], c[1], c[2], c[3], c[4], c[5]
    lx, ly, lz = angmom[0], angmom[1], angmom[2]
    c00, c01, c02 = yy * zz - yz * yz, xz * yz - xy * zz, xy * yz - xz * yy
    c11, c12, c22 = xx * zz - xz * xz, xy * xz - xx * yz, xx * yy - xy * xy
    det = xx * c00 + xy * c01 + xz * c02
    wx = (c00 * lx + c01 * ly + c02 * lz) / det
    wy = (c01 * lx + c11 * ly + c12 * lz) / det
    wz = (c02 * lx + c12 * ly + c22 * lz) / det
    out = np.empty(3)
    out[0] = R_trunk[0, 0] * wx + R_trunk[1, 0] * wy + R_trunk[2, 0] * wz
    out[1] = R_trunk[0, 1] * wx + R_trunk[1, 1] * wy + R_trunk[2, 1] * wz
    out[2] = R_trunk[0, 2] * wx + R_trunk[1, 2] * wy + R_trunk[2, 2] * wz
    return out


@njit(cache=True)
def centroidal_omega(ones_tree: np.ndarray, cinert_tree: np.ndarray, angmom: np.ndarray,
                     R_trunk: np.ndarray) -> np.ndarray:
    """(3,) the whole robot's angular velocity, trunk frame, rad/s, from MuJoCo's data after ``mj_subtreeVel``
    (:meth:`jumpcli.sim.simulation.Simulation.centroidal_inputs`: the robot's bodies' ``cinert`` rows, ones,
    the trunk's subtree angular momentum and rotation), by :func:`_centroidal_omega`: a new array."""
    return _centroidal_omega(ones_tree, cinert_tree, angmom, R_trunk)


@njit(cache=True)
def centroidal_omega_attitude(ones_tree: np.ndarray, cinert_tree: np.ndarray, angmom: np.ndarray,
                              R_trunk: np.ndarray, R_prev: np.ndarray, omega_prev: np.ndarray,
                              dt: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """A tracking tick's whole-robot angular velocity and attitude in one call: :func:`centroidal_omega`, and the
    attitude ``R_prev`` (3, 3) stepped by the last tick's angular velocity ``omega_prev`` (3,) over ``dt`` s,
    ``R_prev exp(omega_prev dt)`` (:func:`exp_scaled_into`'s arithmetic, then BLAS's ``dgemm`` by ``np.dot``, as
    numpy's ``ndarray.dot``). Returns (omega (3,), R (3, 3), True), new arrays; (omega, scratch, False) when the
    step's vector is not finite (the caller takes numpy's ``so3.exp``)."""
    omega = _centroidal_omega(ones_tree, cinert_tree, angmom, R_trunk)
    step = np.empty((3, 3))
    if not _exp_into(omega_prev[0] * dt, omega_prev[1] * dt, omega_prev[2] * dt, step):
        return omega, step, False
    return omega, np.dot(R_prev, step), True


# ----------------------------------------------------------------------------------------------- runrtf


@njit(cache=True)
def _leg_jacobian_into(cdof: np.ndarray, subtree_com: np.ndarray, geom_xpos: np.ndarray, foot_geom: np.ndarray,
                       foot_root: np.ndarray, foot_radius_m: float, leg_dofs: np.ndarray, k: int,
                       J: np.ndarray) -> None:
    """Foot ``k``'s block of :meth:`jumpcli.sim.simulation.Simulation.leg_jacobians_world` into ``J`` (3, 3):
    MuJoCo's ``mj_jac`` (translation) of its contact point on its own leg's joints, from the tables of
    :meth:`Simulation.foot_jacobian_tables` (a column ``cdof_lin + cdof_ang x (point - subtree_com[root])``,
    ``mju_cross`` then the sum, its operations in its order; 0 for a joint off the foot's chain)."""
    g = foot_geom[k]
    r = foot_root[k]
    # The contact point (the sphere's centre less (0, 0, radius), as the simulator forms it) less the root's COM.
    ox = (geom_xpos[g, 0] - 0.0) - subtree_com[r, 0]
    oy = (geom_xpos[g, 1] - 0.0) - subtree_com[r, 1]
    oz = (geom_xpos[g, 2] - foot_radius_m) - subtree_com[r, 2]
    for j in range(3):
        i = leg_dofs[k, j]
        if i < 0:
            J[0, j] = 0.0
            J[1, j] = 0.0
            J[2, j] = 0.0
            continue
        a0, a1, a2 = cdof[i, 0], cdof[i, 1], cdof[i, 2]
        J[0, j] = cdof[i, 3] + (a1 * oz - a2 * oy)
        J[1, j] = cdof[i, 4] + (a2 * ox - a0 * oz)
        J[2, j] = cdof[i, 5] + (a0 * oy - a1 * ox)


@njit(cache=True)
def gait_tick_torques(tables: tuple, bias: np.ndarray, forces: np.ndarray, stance: np.ndarray, feet: np.ndarray,
                      v_trunk: np.ndarray, trunk_pos: np.ndarray, w_world: np.ndarray, qd: np.ndarray,
                      targets: np.ndarray, vel_des: np.ndarray, kp: np.ndarray, kd: np.ndarray, limit: np.ndarray,
                      forces_out: np.ndarray, tau: np.ndarray) -> int:
    """The gait's legs of one tick in one call (:meth:`jumpcli.control.gait.LocomotionController._torques`,
    "jacobian-transpose" with "cartesian" swing, or every foot down): each foot's Jacobian on its own leg
    (:func:`_leg_jacobian_into`, ``tables`` :meth:`jumpcli.sim.simulation.Simulation.foot_jacobian_tables`' seven
    in :func:`foot_forces_joint_torques`' order), the MPC's ``forces`` (4, 3) kept for the feet in ``stance`` (4,)
    and 0 for the others into ``forces_out`` (4, 3), then :func:`gait_leg_torques`' formulas into ``tau`` (12,).
    Every foot down, ``bias - J^T f`` is ``mj_applyFT``'s ``J^T f`` to the same numbers (its skipped zero force
    components add a signed zero to a sum). Returns :func:`saturated_joints` of ``tau`` against ``limit``."""
    cdof, subtree_com, geom_xpos, foot_geom, foot_root, foot_radius_m, leg_dofs = tables
    legs = np.empty((4, 3, 3))
    for k in range(4):
        _leg_jacobian_into(cdof, subtree_com, geom_xpos, foot_geom, foot_root, foot_radius_m, leg_dofs, k, legs[k])
        for i in range(3):
            forces_out[k, i] = forces[k, i] if stance[k] else 0.0
    gait_leg_torques(bias, legs, forces_out, stance, feet, v_trunk, trunk_pos, w_world, qd, targets, vel_des, kp,
                     kd, tau)
    return saturated_joints(tau, limit)


@njit(cache=True)
def gait_tick_feet(t: float, clock: np.ndarray, offsets: np.ndarray, R: np.ndarray, p: np.ndarray, v: np.ndarray,
                   w_world: np.ndarray, v_ref: np.ndarray, e_max: float, dt: float, p_des: np.ndarray,
                   numbers: np.ndarray, contact: np.ndarray, prev_stance: np.ndarray, feet: np.ndarray,
                   neutral: np.ndarray, carried: tuple, sched: np.ndarray, frac: np.ndarray, phase_out: np.ndarray,
                   theta: np.ndarray, stance: np.ndarray, late: np.ndarray, touchdown: np.ndarray,
                   targets: np.ndarray, vel_des: np.ndarray, due: bool, mpc: np.ndarray, x0: np.ndarray,
                   x_ref: np.ndarray, mpc_sched: np.ndarray, lever: np.ndarray) -> bool:
    """The gait tick up to its QP (:meth:`jumpcli.control.gait.LocomotionController.command` and its QP's set-up,
    once ``_solve_mpc``, their rules and arithmetic in their order) in one call: the clock at ``t`` (``clock`` (3,): the gait's start,
    s, period, s, duty; ``offsets`` (4,)) into ``sched`` (4,) bool, ``frac`` (4,) and ``phase_out`` (4,): walking
    (1 or 0), the cycle index, the cycle phase and the time to the next cycle, s (:meth:`LocomotionController._clock`);
    roll, pitch, yaw of ``R`` (3, 3) into ``theta`` (3,) (:func:`jumpcli.control.gait.euler_zyx`); the reference
    position ``p_des`` (2,), m, moved on by ``v_ref`` (2,) m/s over ``dt`` s within ``e_max`` m of the COM ``p``
    (3,) in place; then :func:`gait_feet` (``numbers`` its :data:`FEET_NUMBERS`; ``carried`` its ``prev_sched``,
    ``latched``, ``stance_start_t``, ``swing_start``, updated in place, ``prev_sched`` set to ``sched``).

    The QP is due when ``due`` (its period) or a foot's stance differs from ``prev_stance`` (4,) bool; then its
    state ``x0`` (12,) (``theta``, ``p``, ``w_world`` (3,), ``v`` (3,)) and :func:`gait_mpc_setup` into ``x_ref``,
    ``mpc_sched``, ``lever``, with ``mpc`` (3,): the initial heading (yaw), rad, unwrapped near the yaw now, the
    commanded body height over the lowest liftoff point, m, and the QP's step, s. Returns whether it is due."""
    gait_start, period, duty = clock[0], clock[1], clock[2]
    rel = (t - gait_start) / period
    walking = not rel < 0.0
    if not walking:
        for k in range(4):
            sched[k] = True
            frac[k] = 0.0
        phase_out[0], phase_out[1], phase_out[2], phase_out[3] = 0.0, -1.0, 0.0, -rel * period
    else:
        # A hair of slack so that t = start + k T lands in cycle k despite rounding.
        index = math.floor(rel + 1e-9)
        ph = _min(_max(rel - index, 0.0), 1.0 - 1e-12)
        for k in range(4):
            local = (ph - offsets[k]) % 1.0
            if local < duty:
                sched[k] = True
                frac[k] = local / duty
            else:
                sched[k] = False
                frac[k] = (local - duty) / (1.0 - duty)
        phase_out[0], phase_out[1], phase_out[2], phase_out[3] = 1.0, index, ph, (1.0 - ph) * period
    theta[0] = math.atan2(R[2, 1], R[2, 2])
    theta[1] = -math.asin(_min(_max(R[2, 0], -1.0), 1.0))
    theta[2] = math.atan2(R[1, 0], R[0, 0])
    px, py, vx, vy = p[0], p[1], v[0], v[1]
    vx_ref, vy_ref = v_ref[0], v_ref[1]
    p_des[0] = px + _min(_max(p_des[0] + vx_ref * dt - px, -e_max), e_max)
    p_des[1] = py + _min(_max(p_des[1] + vy_ref * dt - py, -e_max), e_max)
    prev_sched, latched, stance_start_t, swing_start = carried
    tick = np.empty(7)
    tick[0], tick[1], tick[2], tick[3], tick[4], tick[5], tick[6] = t, px, py, vx, vy, vx_ref, vy_ref
    gait_feet(tick, numbers, walking, sched, prev_sched, frac, contact, prev_stance, feet, neutral, latched,
              stance_start_t, swing_start, stance, late, touchdown, targets, vel_des)
    solve = due
    for k in range(4):
        prev_sched[k] = sched[k]
        if stance[k] != prev_stance[k]:
            solve = True
    if not solve:
        return False
    for i in range(3):
        x0[i], x0[3 + i], x0[6 + i], x0[9 + i] = theta[i], p[i], w_world[i], v[i]
    yaw_ref = theta[2] + (mpc[0] - theta[2] + math.pi) % (2.0 * math.pi) - math.pi
    ground = swing_start[0, 2]           # the lowest liftoff point (numpy's min: a NaN wins)
    for k in range(1, 4):
        z = swing_start[k, 2]
        if math.isnan(z) or z < ground:
            ground = z
    gait_mpc_setup(t, gait_start, period, duty, offsets, mpc[2], stance, feet, touchdown, p, vx_ref, vy_ref,
                   p_des[0], p_des[1], yaw_ref, ground + mpc[1], x_ref, mpc_sched, lever)
    return True


@njit(cache=True)
def _smoothstep(s: float) -> float:
    """:func:`jumpcli.control.phase.smoothstep`: ``3 s^2 - 2 s^3`` of ``s`` clipped to [0, 1]."""
    s = _min(_max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True)
def takeoff_swing_torques(k: int, swing: np.ndarray, contact_plan: np.ndarray, next_td: np.ndarray,
                          feet_plan: np.ndarray, dt: float, numbers: np.ndarray, start_k: np.ndarray,
                          start_p: np.ndarray, retract: np.ndarray, has_retract: np.ndarray, tables: tuple,
                          bias: np.ndarray, feet: np.ndarray, foot_contact: np.ndarray, R: np.ndarray,
                          qvel: np.ndarray, trunk_pos: np.ndarray, q: np.ndarray, qd: np.ndarray,
                          kp: np.ndarray, kd: np.ndarray, kp_joint: np.ndarray, kd_joint: np.ndarray,
                          tau: np.ndarray) -> int:
    """:meth:`jumpcli.control.takeoff_phase.TakeoffSwing.torques` at plan sample ``k`` in one call, its rules and
    arithmetic in its order (its 3 x 3 products by BLAS's ``dgemv`` through ``np.dot``, as numpy's ``@``), for
    the legs in ``swing`` (4,) bool; ``tau`` (12,) is 0 for the others.

    The plan's ``contact_plan`` (M, 4) bool, ``next_td`` (M, 4) (each swing's next touchdown sample, -1: none),
    ``feet_plan`` (M, 4, 3) footholds, m; ``numbers`` (3,): the swing's height, m, and probe depth, m, ``dt`` s.
    Carried, updated here: ``start_k`` (4,) the sample each foot's swing started (-1: none) and ``start_p``
    (4, 3) where, m. ``retract`` (12,) the joint targets of the legs pulled in for good (for the feet with
    ``has_retract``). ``tables``: :meth:`jumpcli.sim.simulation.Simulation.foot_jacobian_tables`' seven; ``bias``
    (12,) the joints' gravity and Coriolis torques; ``feet`` (4, 3) the feet seen, m, ``foot_contact`` (4,) seen;
    ``R`` (3, 3) the trunk seen; ``qvel`` (nv,) the free joint's velocities first; ``trunk_pos`` (3,) m; ``q``,
    ``qd`` (12,) the joints'. ``kp``, ``kd`` (3,): the swing's Cartesian gains (world x, y, z); ``kp_joint``,
    ``kd_joint`` (12,) the joint PD of a leg pulled in.

    Returns the feet left to the caller, as bits: a leg pulling in for good whose joint targets are not in
    ``retract`` yet, or whose foot the ground still holds (its foot force's upward part, by a 3 x 3 solve)."""
    cdof, subtree_com, geom_xpos, foot_geom, foot_root, foot_radius_m, leg_dofs = tables
    height, probe = numbers[0], numbers[1]
    for j in range(12):
        tau[j] = 0.0
    w_body = np.empty(3)
    for a in range(3):
        w_body[a] = qvel[3 + a]
    w = np.dot(R, w_body)
    J = np.empty((3, 3))
    target = np.empty(3)
    vel = np.empty(3)
    force = np.empty(3)
    qd_leg = np.empty(3)
    left = 0
    for i in range(4):
        if not swing[i]:
            continue
        if contact_plan[k, i]:
            # Planned down, not in contact yet: reach for the foothold.
            target[0], target[1], target[2] = (feet_plan[k, i, 0] - 0.0, feet_plan[k, i, 1] - 0.0,
                                               feet_plan[k, i, 2] - probe)
            vel[0], vel[1], vel[2] = 0.0, 0.0, 0.0
        else:
            k_td = next_td[k, i]
            if start_k[i] < 0 or start_k[i] > k:
                start_k[i] = k
                for a in range(3):
                    start_p[i, a] = feet[i, a]
            k0 = start_k[i]
            if k_td < 0:
                if not has_retract[i] or foot_contact[i]:
                    left |= 1 << i
                    continue
                for a in range(3):
                    c = 3 * i + a
                    pd = kp_joint[c] * (retract[c] - q[c]) - kd_joint[c] * qd[c]
                    tau[c] = bias[c] + pd
                continue
            span = max(k_td - k0, 1) * dt
            s = _min((k - k0) * dt / span, 1.0)
            b, db = _smoothstep(s), 6.0 * s * (1.0 - s) / span
            if s < 0.5:
                bump, dbump = math.sin(math.pi * s), math.pi * math.cos(math.pi * s) / span
            else:
                # Down from the apex by a smoothstep: the foot arrives with no vertical speed of its own.
                u = 2.0 * s - 1.0
                bump, dbump = 1.0 - _smoothstep(u), -12.0 * u * (1.0 - u) / span
            if s >= 1.0:
                target[0], target[1], target[2] = (feet_plan[k_td, i, 0] - 0.0, feet_plan[k_td, i, 1] - 0.0,
                                                   feet_plan[k_td, i, 2] - probe)
                vel[0], vel[1], vel[2] = 0.0, 0.0, 0.0
            else:
                for a in range(3):
                    p0, p1 = start_p[i, a], feet_plan[k_td, i, a]
                    target[a] = p0 + (p1 - p0) * b + (height * bump if a == 2 else 0.0)
                    vel[a] = (p1 - p0) * db + (height * dbump if a == 2 else 0.0)
        _leg_jacobian_into(cdof, subtree_com, geom_xpos, foot_geom, foot_root, foot_radius_m, leg_dofs, i, J)
        for a in range(3):
            qd_leg[a] = qd[3 * i + a]
        Jqd = np.dot(J, qd_leg)
        rx, ry, rz = feet[i, 0] - trunk_pos[0], feet[i, 1] - trunk_pos[1], feet[i, 2] - trunk_pos[2]
        # The foot's world velocity: the trunk's at the foot (so3.cross3's arithmetic) and the leg's own.
        v0 = (qvel[0] + (w[1] * rz - w[2] * ry)) + Jqd[0]
        v1 = (qvel[1] + (w[2] * rx - w[0] * rz)) + Jqd[1]
        v2 = (qvel[2] + (w[0] * ry - w[1] * rx)) + Jqd[2]
        force[0] = kp[0] * (target[0] - feet[i, 0]) + kd[0] * (vel[0] - v0)
        force[1] = kp[1] * (target[1] - feet[i, 1]) + kd[1] * (vel[1] - v1)
        force[2] = kp[2] * (target[2] - feet[i, 2]) + kd[2] * (vel[2] - v2)
        JTf = np.dot(J.T, force)
        for a in range(3):
            tau[3 * i + a] = bias[3 * i + a] + JTf[a]
    return left
# ----------------------------------------------------------------------------------------------- tick9


@njit(cache=True)
def eliminate_into(A: np.ndarray, n: int, m: int) -> bool:
    """:func:`jumpcli.sim.simulation._eliminate`'s arithmetic in its order on ``A`` (n, n + m), in place: the n x n
    system by Gaussian elimination with partial pivoting, its m right-hand sides' answers into the last m columns;
    False when a pivot is 0."""
    for c in range(n):
        p = c
        best = abs(A[c, c])
        for r in range(c + 1, n):
            v = abs(A[r, c])
            if v > best:
                best, p = v, r
        if best == 0.0:
            return False
        if p != c:
            for j in range(n + m):
                A[c, j], A[p, j] = A[p, j], A[c, j]
        inv = 1.0 / A[c, c]
        for r in range(c + 1, n):
            fct = A[r, c] * inv
            if fct != 0.0:
                for j in range(c + 1, n + m):
                    A[r, j] -= fct * A[c, j]
    for j in range(n, n + m):
        for r in range(n - 1, -1, -1):
            s = A[r, j]
            for c in range(r + 1, n):
                s -= A[r, c] * A[c, j]
            A[r, j] = s / A[r, r]
    return True


@njit(cache=True)
def inverse_dynamics_tau_by_legs(M_sparse: np.ndarray, cdof: np.ndarray, cdof_dot: np.ndarray, cvel: np.ndarray,
                                 subtree_com: np.ndarray, geom_xpos: np.ndarray, qvel: np.ndarray,
                                 qfrc_passive: np.ndarray, qfrc_bias: np.ndarray, layout: np.ndarray,
                                 foot_radius: float, scratch: np.ndarray, forces: np.ndarray, stance: np.ndarray,
                                 tau: np.ndarray) -> int:
    """:meth:`jumpcli.sim.simulation.Simulation.inverse_dynamics_torques` without desired swing accelerations (0),
    solved by its legs (:meth:`~jumpcli.sim.simulation.Simulation._inverse_dynamics_by_legs`' operations in its
    order: the same numbers), from MuJoCo's data of the last forward pass
    (:meth:`~jumpcli.sim.simulation.Simulation.inverse_dynamics_inputs`: the sparse mass matrix ``M_sparse``
    (nnz,), the arrays :func:`_foot_jacobians` reads, ``qvel``, ``qfrc_passive``, ``qfrc_bias`` (nv,); ``layout``,
    the int table of how to read them (its rows: nv, the feet, the feet rows' width, nnz, the base's first dof; the
    feet's table (4, width) and the dofs' (nv, 2) of :func:`_foot_jacobians`; the mass matrix's entries' rows and
    columns (nnz, 2); the joints' dofs (12,)); the feet's radius; scratch (2, 4, 3, nv) for the feet's Jacobians
    and their derivatives), the ground forces ``forces`` (4, 3) world, N, on the feet in ``stance`` (4,) bool: the
    joint torques (12,) N m into ``tau``. Each stance leg's 3 x 3 block and then the base's 6 x 6 system by
    :func:`eliminate_into`: ~4 us a takeoff tick less than the whole 18 x 18 system by LAPACK's LU. Returns OK, or
    NONFINITE when a block is singular, the torques are not finite, or the robot is not a floating base with a
    leg of 3 joints per foot (a foot's dof chain not the base's and its own leg's); the caller then takes the method."""
    nv, n_feet, width, nnz, root_dof = layout[0], layout[1], layout[2], layout[3], layout[4]
    n_legs = 3 * n_feet
    if nv != 6 + n_legs:
        return NONFINITE
    at = 5
    feet = layout[at:at + n_feet * width].reshape((n_feet, width))
    at += n_feet * width
    dofs = layout[at:at + 2 * nv].reshape((nv, 2))
    at += 2 * nv
    entries = layout[at:at + 2 * nnz].reshape((nnz, 2))
    at += 2 * nnz
    joint_dofs = layout[at:at + n_legs]
    for k in range(n_feet):
        for n in range(3, width):
            i = feet[k, n]
            if i >= 0 and not (root_dof <= i < root_dof + 6 or i == joint_dofs[3 * k] or i == joint_dofs[3 * k + 1]
                               or i == joint_dofs[3 * k + 2]):
                return NONFINITE
    M = np.zeros((nv, nv))
    for a in range(nnz):
        M[entries[a, 0], entries[a, 1]] = M_sparse[a]
        M[entries[a, 1], entries[a, 0]] = M_sparse[a]
    jac, jac_dot = scratch[0], scratch[1]
    _foot_jacobians(cdof, cdof_dot, cvel, subtree_com, geom_xpos, foot_radius, feet, dofs, stance, jac, jac_dot)
    rhs_dyn = np.empty(nv)                             # M qdd - S^T tau, with sum_k J_k^T f_k
    for c in range(nv):
        s = qfrc_passive[c] - qfrc_bias[c]
        for k in range(n_feet):
            if stance[k]:
                for a in range(3):
                    s += forces[k, a] * jac[k, a, c]
        rhs_dyn[c] = s
    S = np.empty((6, 7))
    for i in range(6):
        for j in range(6):
            S[i, j] = M[root_dof + i, root_dof + j]
        S[i, 6] = rhs_dyn[root_dof + i]
    X = np.empty((n_feet, 3, 10))
    for k in range(n_feet):
        if not stance[k]:
            continue
        Xk = X[k]
        # [J_kk | -dJ_k qd | J_kb] solved for [g_k | G_k].
        for a in range(3):
            s = 0.0
            for c in range(nv):
                s += jac_dot[k, a, c] * qvel[c]
            for b in range(3):
                Xk[a, b] = jac[k, a, joint_dofs[3 * k + b]]
            Xk[a, 3] = -s
            for j in range(6):
                Xk[a, 4 + j] = jac[k, a, root_dof + j]
        if not eliminate_into(Xk, 3, 7):
            return NONFINITE
        for i in range(6):
            for b in range(3):
                m_ib = M[root_dof + i, joint_dofs[3 * k + b]]
                S[i, 6] -= m_ib * Xk[b, 3]
                for j in range(6):
                    S[i, j] -= m_ib * Xk[b, 4 + j]
    if not eliminate_into(S, 6, 1):
        return NONFINITE
    qdd = np.zeros(nv)
    for j in range(6):
        qdd[root_dof + j] = S[j, 6]
    for k in range(n_feet):
        if stance[k]:
            for b in range(3):
                s = X[k, b, 3]
                for j in range(6):
                    s -= X[k, b, 4 + j] * S[j, 6]
                qdd[joint_dofs[3 * k + b]] = s
    for r in range(n_legs):
        d = joint_dofs[r]
        s = 0.0
        for c in range(nv):
            s += M[d, c] * qdd[c]
        tau[r] = s - rhs_dyn[d]
    for r in range(n_legs):
        if not math.isfinite(tau[r]):
            return NONFINITE
    return OK


# ----------------------------------------------------------------------------------------------- gen5


@njit(cache=True)
def _torque_free_rates(q0: float, q1: float, q2: float, q3: float, l0: float, l1: float, l2: float,
                       inv: tuple) -> tuple:
    """The torque-free body's rates: the quaternion's ``q' = q (0, w) / 2`` and the body-frame angular momentum's
    ``L' = L x w``, with ``w = inv L`` (``inv``: the inverse inertia's 9 entries, row-major, body frame)."""
    w0 = inv[0] * l0 + inv[1] * l1 + inv[2] * l2
    w1 = inv[3] * l0 + inv[4] * l1 + inv[5] * l2
    w2 = inv[6] * l0 + inv[7] * l1 + inv[8] * l2
    return (0.5 * (-q1 * w0 - q2 * w1 - q3 * w2), 0.5 * (q0 * w0 + q2 * w2 - q3 * w1),
            0.5 * (q0 * w1 + q3 * w0 - q1 * w2), 0.5 * (q0 * w2 + q1 * w1 - q2 * w0),
            l1 * w2 - l2 * w1, l2 * w0 - l0 * w2, l0 * w1 - l1 * w0)


@njit(cache=True)
def torque_free_turn_rate(omega: np.ndarray, t_s: float, inertia: np.ndarray, max_step_rad: float,
                          out: np.ndarray) -> int:
    """The constant body rate, rad/s, into ``out`` (3,), that turns a rigid body as its torque-free flight turns it
    in ``t_s`` (s > 0) from the body rate ``omega`` (3,) (:func:`jumpcli.control.flight.torque_free_turn_rate_body`).

    ``inertia`` (3, 3): the body's inertia, body frame (symmetric, positive definite). Classical Runge-Kutta on the
    attitude's quaternion and the body-frame angular momentum ``L = inertia omega`` together, in steps of at most
    ``max_step_rad`` of turn (``|omega| h``); the quaternion's turn (angle in [0, pi]) over ``t_s``. OK, or NONFINITE
    (the caller keeps ``omega``)."""
    a, b, c = inertia[0, 0], inertia[0, 1], inertia[0, 2]
    d, e, f = inertia[1, 1], inertia[1, 2], inertia[2, 2]
    # The inverse by cofactors (symmetric).
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    inv = (c00 / det, c01 / det, c02 / det, c01 / det, c11 / det, c12 / det, c02 / det, c12 / det, c22 / det)
    l0 = a * omega[0] + b * omega[1] + c * omega[2]
    l1 = b * omega[0] + d * omega[1] + e * omega[2]
    l2 = c * omega[0] + e * omega[1] + f * omega[2]
    speed = math.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2])
    if not (math.isfinite(speed + l0 + l1 + l2 + t_s + inv[0] + inv[4] + inv[8]) and t_s > 0.0):
        return NONFINITE
    n = max(int(math.ceil(speed * t_s / max_step_rad)), 1)
    h = t_s / n
    q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
    for _ in range(n):
        a0, a1, a2, a3, a4, a5, a6 = _torque_free_rates(q0, q1, q2, q3, l0, l1, l2, inv)
        g = 0.5 * h
        b0, b1, b2, b3, b4, b5, b6 = _torque_free_rates(q0 + g * a0, q1 + g * a1, q2 + g * a2, q3 + g * a3,
                                                        l0 + g * a4, l1 + g * a5, l2 + g * a6, inv)
        c0, c1, c2, c3, c4, c5, c6 = _torque_free_rates(q0 + g * b0, q1 + g * b1, q2 + g * b2, q3 + g * b3,
                                                        l0 + g * b4, l1 + g * b5, l2 + g * b6, inv)
        d0, d1, d2, d3, d4, d5, d6 = _torque_free_rates(q0 + h * c0, q1 + h * c1, q2 + h * c2, q3 + h * c3,
                                                        l0 + h * c4, l1 + h * c5, l2 + h * c6, inv)
        s6 = h / 6.0
        q0 += s6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        q1 += s6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        q2 += s6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        q3 += s6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        l0 += s6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        l1 += s6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        l2 += s6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
    # The quaternion's rotation vector with its angle in [0, pi] (q and -q are the same turn).
    sign = -1.0 if q0 < 0.0 else 1.0
    w, vx, vy, vz = sign * q0, sign * q1, sign * q2, sign * q3
    norm_v = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not math.isfinite(norm_v + w):
        return NONFINITE
    scale = 2.0 * math.atan2(norm_v, w) / norm_v if norm_v > 1e-12 else 2.0 / math.sqrt(w * w + norm_v * norm_v)
    out[0], out[1], out[2] = scale * vx / t_s, scale * vy / t_s, scale * vz / t_s
    return OK


# ----------------------------------------------------------------------------------------------- tick8

# The answer is the unconstrained minimiser, which meets every row (vboc_scaled_qp_data): no solver needed.
UNCONSTRAINED = 4

# The OSQP VBOC's per-sample table (vboc_row_scale_table): vboc_sample_table's columns, then P (12, 12), then the
# rows' scales, filled on the sample's first scaled tick (_row_scales_into: the cone rows' (4, 7), the feet's diagonal
# blocks of P^-1 (4, 3, 3), a mark). Its constants: vboc_constants', then vboc_row_scale_part's (the constraint
# matrix's set-up values, each one's row and column as floats, the friction coefficient).
_ROW_P, _ROW_SCALES = (453, 597), (597, 662)
_CONST_A_VALUES = 78


def vboc_row_scale_table(sample_table: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(M+1, 662) :func:`vboc_sample_table`'s table with, per sample, ``P`` (M+1, 12, 12) and room for the rows'
    scales (zeros: not yet there) after it (:func:`vboc_scaled_qp_data`, which fills them: the table is writable)."""
    n = len(sample_table)
    table = np.ascontiguousarray(np.concatenate([sample_table, np.asarray(P, dtype=float).reshape(n, 144),
                                                 np.zeros((n, _ROW_SCALES[1] - _ROW_SCALES[0]))], axis=1))
    assert table.shape[1] == _ROW_SCALES[1]
    return table


def vboc_row_scale_part(A_values: np.ndarray, A_rows: np.ndarray, A_cols: np.ndarray, mu: float) -> np.ndarray:
    """What :func:`vboc_scaled_qp_data` reads after :func:`vboc_constants`' array in its constants: the constraint
    matrix's set-up values (nnz,), their rows and their columns (nnz,) each (as floats), and the friction
    coefficient."""
    assert len(A_values) == len(A_rows) == len(A_cols)
    out = np.concatenate([np.asarray(A_values, dtype=float), np.asarray(A_rows, dtype=float),
                          np.asarray(A_cols, dtype=float), [float(mu)]])
    out.flags.writeable = False
    return out


@njit(cache=True)
def _row_scales_into(P: np.ndarray, mu: float, out: np.ndarray) -> bool:
    """One sample's row scales into ``out`` (65,): the cone rows' scales ``(a^T P^-1 a)^-1/2`` (4, 7) and the feet's
    diagonal blocks of ``P^-1`` (4, 3, 3) (each cone row acts on one foot's forces: (1, 0, -mu), (1, 0, mu),
    (0, 1, -mu), (0, 1, mu), then the three axes), both as the rows are scaled: the smallest cone scale made 1, the
    blocks times its square (so the torque rows' scales follow); then 1.0, the mark that they are there. ``P``
    (12, 12) positive definite: ``P^-1``'s blocks by Cholesky, each column solved down to its foot's rows. False
    (nothing marked) if a pivot is not positive."""
    L = np.zeros((12, 12))
    if not _cholesky_factor(P, np.arange(12), 12, L):
        return False
    col = np.empty(12)
    o = 28
    for c in range(12):
        # column c of P^-1 in its foot's rows only: L y = e_c (y zero above c), then L^T x = y down to the foot
        i = c // 3
        for r in range(c):
            col[r] = 0.0
        for r in range(c, 12):
            acc = 1.0 if r == c else 0.0
            for j in range(c, r):
                acc -= L[r, j] * col[j]
            col[r] = acc / L[r, r]
        for r in range(11, 3 * i - 1, -1):
            acc = col[r]
            for j in range(r + 1, 12):
                acc -= L[j, r] * col[j]
            col[r] = acc / L[r, r]
        for a in range(3):
            out[o + 9 * i + 3 * a + c - 3 * i] = col[3 * i + a]
    rows = np.array([[1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu],
                     [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    smallest = np.inf
    for i in range(4):
        for r in range(7):
            acc = 0.0
            for a in range(3):
                for b in range(3):
                    acc += rows[r, a] * out[o + 9 * i + 3 * a + b] * rows[r, b]
            out[7 * i + r] = 1.0 / math.sqrt(acc)
            smallest = _min(smallest, out[7 * i + r])
    for r in range(28):
        out[r] /= smallest
    for n in range(36):
        out[o + n] *= smallest * smallest
    out[64] = 1.0
    return True


@njit(cache=True)
def _unconstrained_answer(row: np.ndarray, consts: np.ndarray, A_flat: np.ndarray, stance: np.ndarray,
                          torque_rows: bool, q: np.ndarray, lu: np.ndarray, x_out: np.ndarray) -> bool:
    """Whether the QP's unconstrained minimiser meets every row: ``x_out`` (12,) minimises ``1/2 x^T P x + q^T x``
    with each swing foot's ``x`` at its equality rows' value (``-f_d``), the stance feet's by a Cholesky solve of
    their block of ``P``; then ``l <= A x <= u`` on the unscaled rows (the cone rows' set-up values, the torque rows'
    values in ``A_flat`` when ``torque_rows``), exactly, no tolerance: True makes ``x_out`` the QP's answer."""
    free = np.empty(12, dtype=np.int64)
    n = 0
    for i in range(4):
        if stance[i]:
            for a in range(3):
                free[n] = 3 * i + a
                n += 1
        else:
            for a in range(3):
                x_out[3 * i + a] = lu[0, 7 * i + 4 + a]            # the swing rows' l = u = -f_d
    # P_ss x_s = -(q_s + P_sw x_w) (landing's _cholesky_solve)
    P = row[_ROW_P[0]:_ROW_P[1]].reshape((12, 12))
    rhs = np.empty(12)
    for r in range(12):
        acc = -q[r]
        for c in range(12):
            if not stance[c // 3]:
                acc -= P[r, c] * x_out[c]
        rhs[r] = acc
    if not _cholesky_solve(P, rhs, free, n, np.empty((12, 12)), np.empty(12), x_out):
        return False
    nnz = A_flat.shape[0]
    Ax = np.zeros(40)
    for e in range(nnz):
        r = int(consts[_CONST_A_VALUES + nnz + e])
        c = int(consts[_CONST_A_VALUES + 2 * nnz + e])
        if r < 28:
            Ax[r] += consts[_CONST_A_VALUES + e] * x_out[c]
        elif torque_rows:
            Ax[r] += A_flat[e] * x_out[c]
    for r in range(40):
        if not (lu[0, r] <= Ax[r] <= lu[1, r]):
            return False
    return True


@njit(cache=True)
def vboc_scaled_qp_data(k: int, table: np.ndarray, consts: np.ndarray, A_index: np.ndarray, p: np.ndarray,
                        R: np.ndarray, v: np.ndarray, w: np.ndarray, feet: np.ndarray, stance: np.ndarray,
                        q_joint: np.ndarray, R_trunk: np.ndarray, torque_rows: bool, A_flat: np.ndarray,
                        s_out: np.ndarray, q_out: np.ndarray, lu_out: np.ndarray, shortcut: bool,
                        x_out: np.ndarray) -> int:
    """:func:`vboc_sample_qp_data` on :func:`vboc_row_scale_table`'s ``table`` and ``consts`` (:func:`vboc_constants`'
    then :func:`vboc_row_scale_part`'s); then (``shortcut``) UNCONSTRAINED, with the answer in ``x_out`` (12,), when the unconstrained
    minimiser meets every row (:func:`_unconstrained_answer`); else every row of the QP scaled by ``e_r = (a_r^T P^-1 a_r)^-1/2`` (``a_r``
    the row on the foot's three forces, ``P^-1`` that foot's block, the table's scaled blocks and cone scales): its
    values in ``A_flat`` (the cone rows' from their set-up values, the torque rows' in place) and its finite bounds
    in ``lu_out``. A torque row that is zero or not finite keeps ``e = 1``; free torque rows (``torque_rows`` False)
    are left as they are. Otherwise the same returns."""
    status = vboc_sample_qp_data(k, table, consts, A_index, p, R, v, w, feet, stance, q_joint, R_trunk, torque_rows,
                                 A_flat, s_out, q_out, lu_out)
    if status != OK:
        return status
    row = table[k]
    if shortcut and _unconstrained_answer(row, consts, A_flat, stance, torque_rows, q_out, lu_out, x_out):
        return UNCONSTRAINED
    infty = consts[_CONST_INFTY]
    nnz = A_flat.shape[0]
    scales = row[_ROW_SCALES[0]:_ROW_SCALES[1]]
    # (P not positive definite, which the controller's set-up rules out: the rows unscaled, e = 1.)
    scaled = scales[64] == 1.0 or _row_scales_into(row[_ROW_P[0]:_ROW_P[1]].reshape((12, 12)),
                                                   consts[_CONST_A_VALUES + 3 * nnz], scales)
    e = np.ones(40)
    if scaled:
        for r in range(28):
            e[r] = scales[r]
    if torque_rows and scaled:
        for i in range(4):
            o = _ROW_SCALES[0] + 28 + 9 * i
            for a in range(3):
                n0, n1, n2 = A_index[i, 3 * a], A_index[i, 3 * a + 1], A_index[i, 3 * a + 2]
                m0, m1, m2 = A_flat[n0], A_flat[n1], A_flat[n2]
                c = (m0 * (row[o] * m0 + row[o + 1] * m1 + row[o + 2] * m2)
                     + m1 * (row[o + 3] * m0 + row[o + 4] * m1 + row[o + 5] * m2)
                     + m2 * (row[o + 6] * m0 + row[o + 7] * m1 + row[o + 8] * m2))
                if c > 0.0 and math.isfinite(c):
                    scale = 1.0 / math.sqrt(c)
                    e[28 + 3 * i + a] = scale
                    A_flat[n0], A_flat[n1], A_flat[n2] = m0 * scale, m1 * scale, m2 * scale
    for n in range(nnz):
        r = int(consts[_CONST_A_VALUES + nnz + n])
        if r < 28:
            A_flat[n] = consts[_CONST_A_VALUES + n] * e[r]
    for r in range(40):
        for j in range(2):
            x = lu_out[j, r]
            if -infty < x < infty:
                lu_out[j, r] = x * e[r]
    return OK
