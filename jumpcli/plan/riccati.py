"""Finite-horizon continuous Riccati equation, integrated backward (docs/method.md section 4).

    -P' = Q + P A + A^T P - P B R^-1 B^T P,    P(t_f) = P_f

integrated from ``t_f = t_grid[-1]`` (liftoff) back to ``t_grid[0]`` with classical RK4,
once per plan, at the control grid (500 Hz), optionally with several RK4 substeps per
grid interval. The result feeds the tracking QP (``du^T H du + 2 s^T P B du``) and its
unconstrained solution, the LQR law ``du = -R^-1 B^T P s`` (:func:`lqr_gain`).

Stiffness, and how many substeps
--------------------------------
Explicit RK4 is stable on a linear mode ``x' = -lam x`` only while ``h lam <~ 2.78``.
Linearised about ``P``, the Riccati flow (in backward time) has the rates
``lam_i + lam_j`` of the closed loop ``A_cl = A - B R^-1 B^T P``, so its stiffness is
about ``2 max|eig(A_cl)|``. Near ``t_f`` that is set by ``P_f``: a terminal weight large
against ``R`` makes it huge. docs/method.md's case, an angular-velocity weight of 5 with
``R = 0.01 I`` (forces in N), gives 7.9e4 1/s for the SRB at hover (m = 9 kg,
I = diag(0.07, 0.26, 0.28) kg m^2): ``h * rate`` = 157 at 2 ms and 16 at 0.2 ms, so RK4
diverges at both. Two remedies:

- Scale ``Q``, ``R`` and ``P_f`` so the closed loop stays well below ``1/dt``. This is
  the better one: a continuous-time gain whose closed loop is faster than 500 Hz cannot
  be realised by a controller sampled at 2 ms anyway.
- Substep: :func:`suggest_substeps` returns the count that keeps ``h * rate`` within a
  safety margin (half the RK4 limit by default) at ``P_f``; 113 for the case above
  (57 is the bare limit).

The estimate is taken at ``P_f``. If ``P`` grows backward from a small ``P_f`` the rate
can rise later; the divergence check then raises :class:`~jumpcli.errors.SolverError`
naming the rate at the last good ``P`` and the substeps it would need.

How it is computed
------------------
The integration is a sequential loop of small (24 x 24) matrix products, so its cost is
numpy's per-call overhead more than arithmetic. Everything that does not depend on ``P``
is computed before the loop, in batches over the grid:

- ``A`` and ``S = B R^-1 B^T`` at every RK4 node and midpoint, packed as ``[A | S]``.
  ``S`` is ``G G^T`` with ``G = B L^-T``, ``R = L L^T``. For :func:`piecewise_linear_ab`
  the knots' ``[A | G]`` are interpolated in one vectorised operation (``G`` is linear in
  ``B``), and rows that are zero at every knot are left out of the products (for the SRB:
  the foot rows, ``dp_i' = 0``, and in ``S`` all but the velocity and angular-velocity rows).
- In the loop (:class:`_RK4Stepper`) an RK4 stage is one product ``P [A | S]``, one
  addition for ``P A + A^T P`` and one product for ``P S P``, written into a preallocated
  stack that also holds ``P`` and ``Q``; every stage input, and the step's result, is then
  one weighted sum over that stack (one matrix-vector product), and ``P`` is symmetrised
  once per step, as before.
- The finiteness and positive-semidefiniteness tests run on blocks of grid points at once
  (a batched Cholesky factorisation certifies the usual, passing case; only if it fails
  are eigenvalues computed). A failure is still reported at the first grid step (backward
  in time) where it occurs, with the message a check after every step gives. (Two
  rounding-level exceptions: within a factor ~10 of the float range's end an overflow can
  show one substep later, the stage sums being formed already scaled by ``h``; and once RK4
  has gone unstable the reported eigenvalue is as sensitive to rounding as the run itself.)
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import numpy as np

from jumpcli.errors import SolverError

__all__ = [
    "ABFunction",
    "check_weights",
    "discrete_riccati",
    "expm_batched",
    "zoh_riccati",
    "integrate_riccati",
    "zoh_discretize",
    "lqr_gain",
    "stiffness_rate",
    "suggest_substeps",
    "piecewise_linear_ab",
    "PiecewiseLinearAB",
]

ABFunction = Callable[[float], tuple[np.ndarray, np.ndarray]]
"""``t [s] -> (A (n, n), B (n, m))``, defined on the whole integration interval."""

# Real-axis stability limit of classical RK4 (h * lambda); the substep guidance keeps a margin below it.
_RK4_STABILITY_LIMIT = 2.785
_DEFAULT_SAFETY = 0.5
# PSD check: smallest eigenvalue may be this far below zero, relative to max(1, |P|_2).
_DEFAULT_PSD_TOL = 1e-8
# The Cholesky certificate of the PSD check is used only for tolerances well above its own
# rounding error (~n^3 eps relative to max|P_ii|, see _psd_failures); smaller ones use eigenvalues.
_CHOLESKY_CERTIFICATE_MARGIN = 4.0
# RK4 nodes and midpoints whose [A | G] are precomputed at once (bounds the memory).
_NODES_PER_BLOCK = 2048
# Matrices per batched Cholesky factorisation of the PSD check: its (fresh) output stays below glibc's default
# 128 KiB mmap threshold (16 x 24 x 24 float64 = 72 KiB), so it comes from memory already mapped.
_PSD_BLOCK = 16

_scratch_buffers = threading.local()


def _scratch(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 array of ``shape`` for a temporary, its contents undefined, reused by this thread from call to call
    (grown when a call needs more). Why: a plan's recursion works through a few MB of per-tick temporaries, and
    arrays that size are fresh memory from the system on every call (glibc maps them anew), whose page faults
    on first touch cost about as much as the arithmetic. Never returned: every result is an array of its own."""
    size = math.prod(shape)
    buf = getattr(_scratch_buffers, name, None)
    if buf is None or buf.size < size:
        buf = np.empty(size)
        setattr(_scratch_buffers, name, buf)
    return buf[:size].reshape(shape)


def _validate_weights(Q: np.ndarray, R: np.ndarray, P_f: np.ndarray, n: int, m: int,
                      checked_QR: bool = False) -> None:
    """ValueError unless ``Q``, ``P_f`` (n, n) and ``R`` (m, m) are finite and symmetric and ``R`` positive
    definite; ``checked_QR``: ``Q`` and ``R`` passed already (:func:`check_weights`), only their shapes and
    ``P_f`` are tested."""
    if Q.shape != (n, n) or P_f.shape != (n, n) or R.shape != (m, m):
        raise ValueError(f"Riccati: expected Q, P_f ({n}, {n}) and R ({m}, {m}); got {Q.shape}, {P_f.shape}, {R.shape}")
    for name, M in (("P_f", P_f),) if checked_QR else (("Q", Q), ("P_f", P_f), ("R", R)):
        # Exactly symmetric (the planner's diagonal weights) passes without the tolerance test; the test is
        # np.allclose's for finite arrays, written out (its own handling of inf and nan cost 35 us a call).
        if not np.isfinite(M).all() or not (np.array_equal(M, M.T) or bool(np.all(
                np.abs(M - M.T) <= 1e-12 * max(1.0, float(np.abs(M).max())) + 1e-10 * np.abs(M.T)))):
            raise ValueError(f"Riccati: {name} must be finite and symmetric")
    if not checked_QR and np.linalg.eigvalsh(R).min() <= 0.0:
        raise ValueError("Riccati: R must be positive definite")


def check_weights(Q: np.ndarray, R: np.ndarray) -> None:
    """ValueError unless ``Q`` (n, n) and ``R`` (m, m) are finite and symmetric and ``R`` positive definite:
    :func:`discrete_riccati`'s test of its weights, for a caller that passes the same ones many times
    (``checked_QR``)."""
    _validate_weights(Q, R, Q, Q.shape[0], R.shape[0])


def _is_psd(P: np.ndarray, tol: float) -> tuple[bool, float]:
    eig = np.linalg.eigvalsh(P)
    return bool(eig[0] >= -tol * max(1.0, float(np.abs(eig).max()))), float(eig[0])


def _psd_failures(Ps: np.ndarray, tol: float) -> np.ndarray:
    """Indices ``i`` where ``Ps[i]`` (finite, symmetric) fails :func:`_is_psd`'s test, in increasing order.

    Same verdict as calling :func:`_is_psd` on each matrix, cheaper in the usual case where
    all pass. A Cholesky factorisation of ``P + c I``, ``c = tol/2 * max(1, d)`` with
    ``d = max|P_ii| <= |P|_2``, that runs to completion proves (backward error of Cholesky,
    Higham, Thm 10.5) ``eig_min(P) >= -c - ~n^2 eps |P|_2 >= -c - ~n^3 eps d``, which is
    within ``tol * max(1, |P|_2) >= 2 c`` as long as ``tol >= 4 n^3 eps`` (1.2e-11 for
    n = 24); below that, and whenever the batch does not factorise, every matrix is decided
    by its eigenvalues.
    """
    if Ps.shape[0] == 0:
        return np.zeros(0, dtype=int)
    n = Ps.shape[-1]
    if tol >= _CHOLESKY_CERTIFICATE_MARGIN * n ** 3 * np.finfo(float).eps:
        diag = np.abs(np.diagonal(Ps, axis1=-2, axis2=-1)).max(axis=-1)
        shift = 0.5 * tol * np.maximum(1.0, diag)
        shifted = _scratch("psd", Ps.shape)
        np.copyto(shifted, Ps)
        shifted.reshape(Ps.shape[0], n * n)[:, ::n + 1] += shift[:, None]     # P + c I, the diagonal alone touched
        try:
            for lo in range(0, Ps.shape[0], _PSD_BLOCK):
                np.linalg.cholesky(shifted[lo:lo + _PSD_BLOCK])
            return np.zeros(0, dtype=int)
        except np.linalg.LinAlgError:
            pass
    eig = np.linalg.eigvalsh(Ps)
    bound = -tol * np.maximum(1.0, np.abs(eig).max(axis=-1))
    return np.flatnonzero(~(eig[:, 0] >= bound))


def stiffness_rate(A: np.ndarray, B: np.ndarray, R: np.ndarray, P: np.ndarray) -> float:
    """Stiffness of the Riccati flow at ``P``: ``2 max|eig(A - B R^-1 B^T P)|`` [1/s].

    Args:
        A: (n, n) state matrix [1/s].
        B: (n, m) input matrix.
        R: (m, m) control weight, positive definite.
        P: (n, n) current Riccati solution.

    Returns:
        Rate [1/s]; RK4 with step ``h`` is stable roughly while ``h * rate < 2.78``.
    """
    S = B @ np.linalg.solve(R, B.T)
    return 2.0 * float(np.abs(np.linalg.eigvals(A - S @ P)).max())


def suggest_substeps(
    A: np.ndarray, B: np.ndarray, R: np.ndarray, P_f: np.ndarray, dt_s: float, safety: float = _DEFAULT_SAFETY
) -> int:
    """RK4 substeps per grid step so that ``(dt_s / substeps) * rate <= safety * 2.78`` at ``P_f``.

    Args:
        A: (n, n) state matrix at ``t_f`` [1/s].
        B: (n, m) input matrix at ``t_f``.
        R: (m, m) control weight.
        P_f: (n, n) terminal cost.
        dt_s: grid step [s].
        safety: fraction of the RK4 stability limit to use, in (0, 1].

    Returns:
        Number of substeps, at least 1.
    """
    if not 0.0 < safety <= 1.0:
        raise ValueError(f"safety must be in (0, 1], got {safety}")
    rate = stiffness_rate(A, B, R, P_f)
    return max(1, int(np.ceil(dt_s * rate / (safety * _RK4_STABILITY_LIMIT))))


def integrate_riccati(
    ab_at: ABFunction,
    t_grid_s: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    P_f: np.ndarray,
    substeps: int = 1,
    psd_tol: float = _DEFAULT_PSD_TOL,
) -> np.ndarray:
    """Integrate ``-P' = Q + P A + A^T P - P B R^-1 B^T P`` backward from ``P(t_grid[-1]) = P_f``.

    Classical RK4 with ``substeps`` equal steps per grid interval; ``P`` is symmetrised
    after every step. See the module docstring for choosing ``substeps`` and for how the
    work is organised.

    Args:
        ab_at: ``t -> (A(t) (n, n), B(t) (n, m))``, called at grid points and midpoints
            (the caller interpolates the plan, e.g. with :func:`piecewise_linear_ab`).
        t_grid_s: (M+1,) strictly increasing times [s]; usually uniform at the control
            step (0.002 s), ending at liftoff.
        Q: (n, n) state weight, symmetric PSD.
        R: (m, m) control weight, symmetric positive definite.
        P_f: (n, n) terminal weight, symmetric PSD.
        substeps: RK4 steps per grid interval, >= 1.
        psd_tol: allowed negative eigenvalue of ``P``, relative to ``max(1, |P|_2)``.

    Returns:
        (M+1, n, n) ``P`` at every grid time, ``P[-1] == P_f``.

    Raises:
        SolverError: ``P`` became non-finite or lost positive semidefiniteness
            (typically explicit RK4 past its stability limit: increase ``substeps``).
        ValueError: malformed arguments.
    """
    t_grid = np.asarray(t_grid_s, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.asarray(R, dtype=float)
    P_f = np.asarray(P_f, dtype=float)
    if t_grid.ndim != 1 or t_grid.size < 1 or not np.all(np.isfinite(t_grid)):
        raise ValueError(f"t_grid_s must be a finite 1-D array, got shape {t_grid.shape}")
    if np.any(np.diff(t_grid) <= 0.0):
        raise ValueError("t_grid_s must be strictly increasing")
    if not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    n = Q.shape[0] if Q.ndim == 2 else -1
    B_f = np.asarray(ab_at(float(t_grid[-1]))[1])
    m = B_f.shape[1] if B_f.ndim == 2 else -1
    _validate_weights(Q, R, P_f, n, m)
    if not _is_psd(Q, psd_tol)[0] or not _is_psd(P_f, psd_tol)[0]:
        raise ValueError("Riccati: Q and P_f must be positive semidefinite")

    coef = _Coefficients(ab_at, R, n, m)
    # The plain symmetric part of Q: P is symmetrised after every step anyway.
    stepper = _RK4Stepper(0.5 * (Q + Q.T), coef.rows, coef.cols, coef.width)

    P_out = np.empty((t_grid.size, n, n))
    P_out[-1] = 0.5 * (P_f + P_f.T)
    stepper.load(P_out[-1])
    step, P = stepper.step, stepper.P
    AS_end = coef.at(t_grid[-1:])[0]
    # Grid intervals per block: their RK4 nodes and midpoints are evaluated together.
    per_block = max(1, _NODES_PER_BLOCK // (2 * substeps))
    j_sub = np.arange(substeps, dtype=float)
    # Overflow is expected when RK4 is unstable; it is detected below and reported as SolverError.
    with np.errstate(over="ignore", invalid="ignore"):
        k_hi = t_grid.size - 1  # the block is grid intervals k_lo .. k_hi - 1, integrated downwards
        while k_hi > 0:
            k_lo = max(0, k_hi - per_block)
            t_hi, t_lo = t_grid[k_lo + 1:k_hi + 1], t_grid[k_lo:k_hi]
            h_all = (t_hi - t_lo) / substeps
            t_sub = t_hi[:, None] - j_sub * h_all[:, None]  # where each substep starts
            t_mid = t_sub - 0.5 * h_all[:, None]
            t_next = t_sub - h_all[:, None]
            t_next[:, -1] = t_lo  # the last substep ends on the grid point
            # Per grid interval k and substep j: the midpoint's, then the far end's coefficients.
            nodes = list(coef.at(np.stack([t_mid, t_next], axis=-1).ravel()))
            AS_start = AS_end
            for k, h in zip(range(k_hi - 1, k_lo - 1, -1), h_all[::-1].tolist()):
                first = 2 * substeps * (k - k_lo)
                for i in range(first, first + 2 * substeps, 2):
                    AS_next = nodes[i + 1]
                    step(AS_end, nodes[i], AS_next, h)
                    AS_end = AS_next
                P_out[k] = P
            finite = np.isfinite(P_out[k_lo:k_hi]).all(axis=(1, 2))
            if not finite.all():
                # Non-finite stays non-finite: the first (latest-time) bad grid point is the failure.
                k = k_lo + int(np.flatnonzero(~finite)[-1])
                # A loss of PSD at a later grid time (an earlier step) is reported first.
                _raise_if_not_psd(P_out, k + 1, k_hi, psd_tol, t_grid, substeps, coef)
                # Replay the step to name the substep where it began.
                # Coefficients at t_grid[k + 1]: where interval k + 1 ended, or where this block began.
                AS_ok = nodes[2 * substeps * (k + 2 - k_lo) - 1] if k + 1 < k_hi else AS_start
                h = float(h_all[k - k_lo])
                stepper.load(P_out[k + 1])
                AS_bad = AS_ok
                for j in range(substeps):
                    i = 2 * (substeps * (k - k_lo) + j)
                    step(AS_bad, nodes[i], nodes[i + 1], h)
                    AS_bad = nodes[i + 1]
                    if not np.isfinite(P).all():
                        break
                t = float(t_sub[k - k_lo, j])
                A_ok, S_ok = coef.full(AS_ok)
                raise SolverError(_divergence_message("became non-finite", float(t_grid[k + 1]), t - h, h,
                                                      A_ok, S_ok, P_out[k + 1], substeps))
            _raise_if_not_psd(P_out, k_lo, k_hi, psd_tol, t_grid, substeps, coef)
            k_hi = k_lo
    return P_out


class _RK4Stepper:
    """Classical RK4 steps backward in time of a symmetric ``P``, held in :attr:`P`, in preallocated arrays.

    The right-hand side (backward time) is ``Q + P A + A^T P - P S P``, with the
    coefficients as :meth:`_Coefficients.at` packs them (``width`` columns): per stage one
    product ``Y = P[:, rows] [A | S]``, then ``M = P A + A^T P`` from ``Y`` and
    ``X = P S P = Y_S P[cols]``. ``P``, ``Q`` and every stage's ``M`` and ``X`` sit in one
    stack, so each RK4 stage input, and the step's result, is one weighted sum over it (a
    single matrix-vector product) instead of a handful of small array operations each:
    a stage costs four numpy calls.
    """

    def __init__(self, Q: np.ndarray, rows: slice, cols: slice, width: int) -> None:
        n = Q.shape[0]
        # Slots: 0 P, 1 Q, then M_i, X_i of the stages i = 1..4 (slots 2i, 2i + 1).
        stack = np.zeros((10, n, n))
        stack[1] = Q
        flat = stack.reshape(10, n * n)
        P = stack[0]
        self.P = P
        """The current ``P`` (n, n), a view: copy it to keep it."""
        P_rows, P_cols = P[:, rows], P[cols]
        stage = np.empty((n, n))  # P at the RK4 stages 2-4
        stage_flat, stage_rows, stage_cols = stage.reshape(n * n), stage[:, rows], stage[cols]
        half = np.empty((n, n))  # half the new P before symmetrising
        half_flat, half_T = half.reshape(n * n), half.T
        Y = np.empty((n, width))
        Y_A, Y_AT, Y_S = Y[:, :n], Y[:, :n].T, Y[:, n:]
        M1, X1, M2, X2, M3, X3, M4, X4 = stack[2:]
        flat4, flat6, flat8 = flat[:4], flat[:6], flat[:8]
        matmul, add, dot, array = np.matmul, np.add, np.dot, np.array
        weights: dict[float, tuple[np.ndarray, ...]] = {}

        def step(AS_end: np.ndarray, AS_mid: np.ndarray, AS_next: np.ndarray, h: float) -> None:
            """One step of length ``h`` from :attr:`P`, coefficients at its start, midpoint and end."""
            w = weights.get(h)
            if w is None:
                # Stage inputs P + c k_i with k_i = Q + M_i - X_i, and half of
                # P + h/6 (k1 + 2 k2 + 2 k3 + k4), whose symmetric part doubled is the new P.
                hh, h6, h12 = 0.5 * h, h / 6.0, h / 12.0
                w = weights[h] = (array([1.0, hh, hh, -hh]), array([1.0, hh, 0.0, 0.0, hh, -hh]),
                                  array([1.0, h, 0.0, 0.0, 0.0, 0.0, h, -h]),
                                  array([0.5, 0.5 * h, h12, -h12, h6, -h6, h6, -h6, h12, -h12]))
            w2, w3, w4, w_end = w
            matmul(P_rows, AS_end, out=Y)
            add(Y_A, Y_AT, out=M1)
            matmul(Y_S, P_cols, out=X1)
            dot(w2, flat4, out=stage_flat)
            matmul(stage_rows, AS_mid, out=Y)
            add(Y_A, Y_AT, out=M2)
            matmul(Y_S, stage_cols, out=X2)
            dot(w3, flat6, out=stage_flat)
            matmul(stage_rows, AS_mid, out=Y)
            add(Y_A, Y_AT, out=M3)
            matmul(Y_S, stage_cols, out=X3)
            dot(w4, flat8, out=stage_flat)
            matmul(stage_rows, AS_next, out=Y)
            add(Y_A, Y_AT, out=M4)
            matmul(Y_S, stage_cols, out=X4)
            dot(w_end, flat, out=half_flat)
            add(half, half_T, out=P)  # exactly symmetric

        self.step = step

    def load(self, P: np.ndarray) -> None:
        """Start from ``P`` (n, n), symmetric."""
        self.P[...] = P


class _Coefficients:
    """``A`` and ``S = B R^-1 B^T`` of the Riccati right-hand side, packed for :class:`_RK4Stepper`.

    A sample is ``[A[rows] | S[rows, cols]]`` (r, n + c), where ``rows`` holds every row in
    which ``A`` or ``B`` is not zero and ``cols`` those where ``B`` is not (``S`` is zero
    outside ``cols x cols``): a zero row adds nothing to ``P A`` or ``P S P``. The rows are
    found from the knots of a :class:`PiecewiseLinearAB`; for any other ``ab_at`` all are kept.

    ``S`` is formed from ``G = B L^-T`` (``R = L L^T``) as ``G G^T``. For a
    :class:`PiecewiseLinearAB` the knots' ``[A | G]`` are interpolated (``G`` is linear in
    ``B``), one vectorised operation for all the times asked for.
    """

    def __init__(self, ab_at: ABFunction, R: np.ndarray, n: int, m: int) -> None:
        self.n, self.m = n, m
        # G = B (L^-1)^T. numpy's LAPACK throughout: small calls into a second BLAS (scipy's)
        # can stall for milliseconds on its thread pool when the cores are busy.
        self._LinvT = np.linalg.inv(np.linalg.cholesky(R)).T
        self._ab_at = ab_at
        self._knots: np.ndarray | None = None
        self.rows: slice = slice(0, n)
        self.cols: slice = slice(0, n)
        self.width = 2 * n  # columns of a sample: n + |cols|
        if isinstance(ab_at, PiecewiseLinearAB):
            A_k, B_k = ab_at.A_knots, ab_at.B_knots
            if A_k.shape[1:] != (n, n) or B_k.shape[1:] != (n, m):
                raise ValueError(f"ab_at: expected A ({n}, {n}), B ({n}, {m}); got {A_k.shape[1:]}, {B_k.shape[1:]}")
            G_k = B_k @ self._LinvT
            used_b = np.any(G_k != 0.0, axis=(0, 2))
            used = used_b | np.any(A_k != 0.0, axis=(0, 2))
            # Zero rows in between are kept: slices of P are views, index arrays would copy.
            self.rows, self.cols = _covering_slice(used), _covering_slice(used_b)
            self._knots = np.concatenate([A_k[:, self.rows], G_k[:, self.rows]], axis=2)
            self._g_cols = _covering_slice(used_b[self.rows])  # cols, counted within rows
            self.width = n + self._g_cols.stop - self._g_cols.start

    def at(self, times: np.ndarray) -> np.ndarray:
        """(N, r, n + c) samples ``[A[rows] | S[rows, cols]]`` at ``times`` (N,)."""
        n = self.n
        if self._knots is not None:
            AG = self._ab_at.interpolate(self._knots, times)
            G = AG[:, :, n:]
            S = G @ np.swapaxes(G[:, self._g_cols], -1, -2)
            return np.concatenate([AG[:, :, :n], S], axis=2)
        m = self.m
        A = np.empty((times.size, n, n))
        B = np.empty((times.size, n, m))
        for i, t in enumerate(times.tolist()):
            A_t, B_t = (np.asarray(x, dtype=float) for x in self._ab_at(t))
            if A_t.shape != (n, n) or B_t.shape != (n, m):
                raise ValueError(f"ab_at({t}): expected A ({n}, {n}), B ({n}, {m}); got {A_t.shape}, {B_t.shape}")
            A[i], B[i] = A_t, B_t
        G = B @ self._LinvT
        return np.concatenate([A, G @ np.swapaxes(G, -1, -2)], axis=2)

    def full(self, AS: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``A`` (n, n) and ``S`` (n, n) from one sample of :meth:`at`."""
        n = self.n
        A = np.zeros((n, n))
        S = np.zeros((n, n))
        A[self.rows] = AS[:, :n]
        S[self.rows, self.cols] = AS[:, n:]
        return A, S


def _covering_slice(mask: np.ndarray) -> slice:
    """The shortest slice holding every ``True`` of ``mask`` (a view of ``P``, never a copy)."""
    idx = np.flatnonzero(mask)
    return slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)


def _raise_if_not_psd(P_out: np.ndarray, k_lo: int, k_hi: int, psd_tol: float, t_grid: np.ndarray, substeps: int,
                      coef: _Coefficients) -> None:
    """SolverError for the latest grid index in ``[k_lo, k_hi)`` whose ``P_out`` is not PSD, if any.

    ``P_out[k]`` comes from the step ``t_grid[k + 1] -> t_grid[k]``, which started from the
    accepted ``P_out[k + 1]``: the message is the one a check right after that step gives.
    """
    bad = _psd_failures(P_out[k_lo:k_hi], psd_tol)
    if bad.size == 0:
        return
    k = k_lo + int(bad[-1])
    eig_min = float(np.linalg.eigvalsh(P_out[k])[0])
    t_hi, t_lo = float(t_grid[k + 1]), float(t_grid[k])
    h = (t_hi - t_lo) / substeps
    A_ok, S_ok = coef.full(coef.at(t_grid[k + 1:k + 2])[0])
    raise SolverError(
        _divergence_message(f"lost positive semidefiniteness (min eigenvalue {eig_min:.3g})",
                            t_hi, t_lo, h, A_ok, S_ok, P_out[k + 1], substeps)
    )


def _divergence_message(what: str, t_ok: float, t_bad: float, h: float, A: np.ndarray, S: np.ndarray,
                        P_ok: np.ndarray, substeps: int) -> str:
    """Say where the integration failed, the RK4 stiffness at the last good ``P`` and what to change."""
    rate = 2.0 * float(np.abs(np.linalg.eigvals(A - S @ P_ok)).max())
    need = int(np.ceil(substeps * h * rate / (_DEFAULT_SAFETY * _RK4_STABILITY_LIMIT)))
    return (
        f"Riccati integration: P {what} at t = {t_bad:.4f} s (RK4 step {h:.3g} s, substeps {substeps}); "
        f"at t = {t_ok:.4f} s the stiffness rate was {rate:.3g} 1/s, h*rate = {h * rate:.3g} against RK4's "
        f"limit ~2.8: use substeps >= {max(need, substeps + 1)} or scale P_f and Q down against R"
    )


def lqr_gain(P: np.ndarray, B: np.ndarray, R: np.ndarray) -> np.ndarray:
    """LQR gain ``K = R^-1 B^T P`` (the law is ``du = -K s``), vectorised over leading axes.

    Args:
        P: (..., n, n) Riccati solution.
        B: (..., n, m) input matrix.
        R: (m, m) control weight, positive definite.

    Returns:
        (..., m, n) gain.
    """
    P = np.asarray(P, dtype=float)
    B = np.asarray(B, dtype=float)
    BtP = np.swapaxes(B, -1, -2) @ P
    R = np.asarray(R, dtype=float)
    return np.linalg.solve(np.broadcast_to(R, BtP.shape[:-2] + R.shape), BtP)


class PiecewiseLinearAB:
    """``A(t)``, ``B(t)`` interpolated linearly between knots; see :func:`piecewise_linear_ab`."""

    def __init__(self, t_knots_s: np.ndarray, A_knots: np.ndarray, B_knots: np.ndarray) -> None:
        t_knots = np.asarray(t_knots_s, dtype=float)
        A_knots = np.asarray(A_knots, dtype=float)
        B_knots = np.asarray(B_knots, dtype=float)
        if t_knots.ndim != 1 or A_knots.shape[0] != t_knots.size or B_knots.shape[0] != t_knots.size:
            raise ValueError("piecewise_linear_ab: knots, A and B must share their first axis")
        if t_knots.size > 1 and np.any(np.diff(t_knots) <= 0.0):
            raise ValueError("piecewise_linear_ab: knot times must be strictly increasing")
        self.t_knots_s, self.A_knots, self.B_knots = t_knots, A_knots, B_knots

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        t_knots, A_knots, B_knots = self.t_knots_s, self.A_knots, self.B_knots
        if t_knots.size == 1 or t <= t_knots[0]:
            return A_knots[0], B_knots[0]
        if t >= t_knots[-1]:
            return A_knots[-1], B_knots[-1]
        k = int(np.searchsorted(t_knots, t, side="right")) - 1
        w = (t - t_knots[k]) / (t_knots[k + 1] - t_knots[k])
        return (1.0 - w) * A_knots[k] + w * A_knots[k + 1], (1.0 - w) * B_knots[k] + w * B_knots[k + 1]

    def interpolate(self, values_knots: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """Any per-knot values (K, ...) interpolated at the times ``t_s`` (N,) as ``A`` is: (N, ...).

        Vectorised; at each time the same arithmetic as :meth:`__call__`, so
        ``interpolate(A_knots, t)[i]`` equals ``self(t[i])[0]`` bit for bit.
        """
        t = np.asarray(t_s, dtype=float).ravel()
        t_knots = self.t_knots_s
        if t_knots.size == 1:
            return np.repeat(values_knots[:1], t.size, axis=0)
        k = np.clip(np.searchsorted(t_knots, t, side="right") - 1, 0, t_knots.size - 2)
        w = ((t - t_knots[k]) / (t_knots[k + 1] - t_knots[k])).reshape((-1,) + (1,) * (values_knots.ndim - 1))
        out = values_knots[k]
        out *= 1.0 - w
        after = values_knots[k + 1]
        after *= w
        out += after
        # Outside the knots the end values are held (in the scalar path's order: the start wins).
        out[t >= t_knots[-1]] = values_knots[-1]
        out[t <= t_knots[0]] = values_knots[0]
        return out


def piecewise_linear_ab(t_knots_s: np.ndarray, A_knots: np.ndarray, B_knots: np.ndarray) -> PiecewiseLinearAB:
    """``ab_at`` for :func:`integrate_riccati` that interpolates ``A``, ``B`` linearly between knots.

    Outside ``[t_knots[0], t_knots[-1]]`` the end values are held (RK4 midpoints never
    leave the grid, but rounding might). :func:`integrate_riccati` recognises the result
    and interpolates the knots' ``[A | B L^-T]`` (``R = L L^T``) in one vectorised operation
    (:meth:`PiecewiseLinearAB.interpolate`) instead of calling it per time.

    Args:
        t_knots_s: (K,) strictly increasing knot times [s].
        A_knots: (K, n, n) state matrices at the knots.
        B_knots: (K, n, m) input matrices at the knots.

    Returns:
        ``t -> (A(t), B(t))``.
    """
    return PiecewiseLinearAB(t_knots_s, A_knots, B_knots)


# --------------------------------------------------------------------------- the sampled system


def expm_batched(M: np.ndarray) -> np.ndarray:
    """Matrix exponentials of a stack ``M`` (..., n, n) by scaling and squaring with a Taylor series.

    Each matrix is scaled by ``2^-s`` until its 1-norm is at most 0.5, the Taylor series is
    summed to degree 12 (truncation error below ``0.5^13 / 13! ~ 2e-14`` relative), and the
    result squared ``s`` times. Plain numpy on the whole stack at once: the plan's
    per-sample blocks are small and many, where one scipy call per matrix costs more in
    overhead than in arithmetic (and importing scipy.linalg costs a plan process ~0.2 s).
    """
    M = np.asarray(M, dtype=float)
    norm = np.abs(M).sum(axis=-2).max(axis=-1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    s_max = int(s.max()) if s.size else 0
    X = M * (0.5 ** s)[..., None, None]
    n = M.shape[-1]
    eye = np.broadcast_to(np.eye(n), M.shape)
    E = eye + X
    term = X
    for k in range(2, 13):
        term = term @ X / k
        E = E + term
    for j in range(s_max):
        sq = s > j
        if sq.all():
            E = E @ E
        else:
            E = np.where(sq[..., None, None], E @ E, E)
    return E


def expm_top_rows(M: np.ndarray, r: int) -> np.ndarray:
    """The top ``r`` rows (..., r, n) of the exponentials of a stack ``M`` (..., n, n) whose rows from ``r``
    on are zero (the rest of each exponential is ``[0, I]``): :func:`_expm_of_top_rows` of ``M[..., :r, :]``."""
    return _expm_of_top_rows(np.asarray(M, dtype=float)[..., :r, :])


def _expm_of_top_rows(top: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The top rows (..., r, n) of ``exp([[F, H], [0, 0]])`` from ``top = [F, H]`` (..., r, n), ``F`` square.

    :func:`expm_batched`'s scaling (the 1-norm to at most 0.5; the zero rows add nothing to it), degree (12)
    and squaring, on ``F`` alone: the exponential's top rows are ``[E, Phi H]`` with ``E = I + F Phi`` and
    ``Phi = sum_k=0..11 F^k / (k + 1)!`` (by Horner: one product a degree), and squaring
    ``[[E, Psi H], [0, I]]`` gives ``[[E^2, (E Psi + Psi) H], [0, I]]``; ``H`` enters by one product at the
    end. The same matrices to rounding as the whole exponential, at a fraction of the work. ``out`` (the shape of
    ``top``): where to write the result (default a new array); the temporaries are scratch arrays
    (:func:`_scratch`), every product written into one.
    """
    r = top.shape[-2]
    norm = np.abs(top).sum(axis=-2).max(axis=-1)
    s = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / 0.5))).astype(int)
    s_max = int(s.max()) if s.size else 0
    X = np.multiply(top, (0.5 ** s)[..., None, None], out=_scratch("expm_X", top.shape))
    F = _scratch("expm_F", top.shape[:-1] + (r,))
    np.copyto(F, X[..., :r])
    flat = F.shape[:-2] + (r * r,)

    def add_to_diagonal(E: np.ndarray, c: float) -> None:
        E.reshape(flat)[..., ::r + 1] += c

    # Four (..., r, r) scratch arrays the products are written into, in turn.
    Phi, spare, E, spare_E = (_scratch(f"expm_{i}", F.shape) for i in range(4))
    Phi[...] = 0.0
    add_to_diagonal(Phi, 1.0 / math.factorial(12))
    for k in range(11, 0, -1):
        Phi, spare = np.matmul(F, Phi, out=spare), Phi
        add_to_diagonal(Phi, 1.0 / math.factorial(k))
    np.matmul(F, Phi, out=E)
    add_to_diagonal(E, 1.0)
    Psi = Phi
    for j in range(s_max):
        sq = s > j
        EPsi = np.matmul(E, Psi, out=spare)
        EPsi += Psi
        if sq.all():
            Psi, spare = EPsi, Psi
            E, spare_E = np.matmul(E, E, out=spare_E), E
        else:
            w = sq[..., None, None]
            np.copyto(Psi, EPsi, where=w)
            np.copyto(E, np.matmul(E, E, out=spare_E), where=w)
    if out is None:
        out = np.empty_like(X)
    out[..., :r] = E
    np.matmul(Psi, X[..., r:], out=out[..., r:])
    return out


def zoh_discretize(A: np.ndarray, B: np.ndarray, dt_s: float,
                   moving_rows: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of ``s' = A s + B u`` with ``u`` held over each step of ``dt_s`` seconds.

    Args:
        A: (K, n, n) continuous state matrices, one per step [1/s].
        B: (K, n, m) input matrices.
        dt_s: the hold (control) period [s].
        moving_rows: given, the rows of ``A`` and ``B`` from this one on are zero (states that do not
            move, e.g. the feet's, ``dp_i' = 0``), and the exponential is formed on the others alone
            (:func:`_expm_of_top_rows`: the same matrices to rounding, much cheaper).

    Returns:
        ``A_d = exp(A dt)`` (K, n, n) and ``B_d = int_0^dt exp(A tau) dtau B`` (K, n, m), from
        one exponential of the block matrix ``[[A, B], [0, 0]] dt`` per step.

    Raises:
        ValueError: ``moving_rows`` given, and a row from it on is not zero.
    """
    K, n, m = B.shape
    if moving_rows is None:
        blk = np.zeros((K, n + m, n + m))
        blk[:, :n, :n] = A * dt_s
        blk[:, :n, n:] = B * dt_s
        E = expm_batched(blk)
        return np.ascontiguousarray(E[:, :n, :n]), np.ascontiguousarray(E[:, :n, n:])
    r = int(moving_rows)
    top = _zoh_top_rows(A, B, dt_s, r)
    A_d = np.zeros((K, n, n))
    A_d[:, :r] = top[:, :, :n]
    A_d[:, r:, r:] = np.eye(n - r)
    B_d = np.zeros((K, n, m))
    B_d[:, :r] = top[:, :, n:]
    return A_d, B_d


def _zoh_top_rows(A: np.ndarray, B: np.ndarray, dt_s: float, r: int, out: np.ndarray | None = None) -> np.ndarray:
    """The top ``r`` rows (K, r, n + m) ``[A_d | B_d]`` of :func:`zoh_discretize`'s exponentials, ``A`` (K, n, n)
    and ``B`` (K, n, m) zero from row ``r`` on (ValueError otherwise); written into ``out`` if given."""
    return _zoh_top_rows_of(((A, B, dt_s),), r, out)


def _zoh_top_rows_of(stretches: tuple[tuple[np.ndarray, np.ndarray, float], ...], r: int,
                     out: np.ndarray | None = None) -> np.ndarray:
    """:func:`_zoh_top_rows` of stretches ``(A, B, dt_s)`` one after the other, (sum K, r, n + m): one batch of
    exponentials (each matrix's arithmetic its own, :func:`_expm_of_top_rows`: the same to the bit as a batch per
    stretch, at one batch's per-call cost)."""
    n, m = stretches[0][1].shape[1:]
    top = _scratch("zoh_top", (sum(B.shape[0] for _, B, _ in stretches), r, n + m))
    k0 = 0
    for A, B, dt_s in stretches:
        if A[:, r:].any() or B[:, r:].any():
            raise ValueError(f"zoh_discretize: moving_rows {r}, but rows from it on are not zero")
        part = top[k0:k0 + B.shape[0]]
        np.concatenate([A[:, :r], B[:, :r]], axis=2, out=part)
        part *= dt_s
        k0 += B.shape[0]
    return _expm_of_top_rows(top, out=out)


def _lu_solve_gufunc():
    """``solve(a, b, out)`` for float64 stacks, written into ``out``: numpy's LAPACK gufunc behind
    :func:`numpy.linalg.solve` called directly (the same LU solve, the same result to the bit) when this numpy
    has it where numpy 1.26-2.x keep it, else :func:`numpy.linalg.solve`. The wrapper's checks and error state
    cost about 4 us a call, a third of a Riccati step; a singular matrix then gives non-finite entries instead of
    LinAlgError."""
    gufunc = getattr(getattr(np.linalg, "_umath_linalg", None), "solve", None)
    if gufunc is None:
        return lambda a, b, out: np.copyto(out, np.linalg.solve(a, b))
    return lambda a, b, out: gufunc(a, b, out=out, signature="dd->d")


_solve = _lu_solve_gufunc()


def discrete_riccati(A_d: np.ndarray, B_d: np.ndarray, Q_d: np.ndarray, R_d: np.ndarray, P_f: np.ndarray,
                     psd_tol: float = _DEFAULT_PSD_TOL,
                     checked_QR: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The finite-horizon discrete-time Riccati recursion of the sampled system, backward from ``P_K = P_f``.

        S_k = R_d + B_k^T P_k+1 B_k,    G_k = B_k^T P_k+1 A_k,
        P_k = Q_d + A_k^T P_k+1 A_k - G_k^T S_k^-1 G_k

    for ``s_k+1 = A_k s_k + B_k u_k`` and the cost ``sum_k (s_k^T Q_d s_k + u_k^T R_d u_k) +
    s_K^T P_f s_K``. It is exact for a controller that holds its command over each step (the
    500 Hz tick), needs no substeps and cannot go stiff: each step is an algebraic update of a
    positive semidefinite matrix, whatever the weights. The optimal command at step ``k`` is
    ``argmin_u u^T S_k u + 2 s_k^T G_k^T u``, i.e. ``u = -S_k^-1 G_k s_k`` unconstrained; the
    tracking QP keeps that cost and adds the force constraints.

    Args:
        A_d: (K, n, n), B_d: (K, n, m): the sampled system per step (:func:`zoh_discretize`).
        Q_d: (n, n) state weight per step, symmetric PSD; R_d: (m, m) control weight per step,
            symmetric positive definite; P_f: (n, n) terminal weight, symmetric PSD.
        psd_tol: allowed negative eigenvalue of ``P``, relative to ``max(1, |P|_2)``.
        checked_QR: ``Q_d`` and ``R_d`` passed :func:`check_weights` already (a caller that uses the same
            ones for every replan tests them once); ``P_f`` is tested every call.

    Returns:
        ``P`` (K+1, n, n) with ``P[K] == P_f``; ``S`` (K, m, m) and ``G`` (K, m, n) per step.

    Raises:
        SolverError: ``P`` became non-finite or lost positive semidefiniteness (it cannot in
        exact arithmetic; this guards against weights that overflow the float range).
        numpy.linalg.LinAlgError: an ``S_k`` is singular or not positive definite (likewise).
    """
    K, n, m = B_d.shape
    _validate_weights(Q_d, R_d, P_f, n, m, checked_QR)
    # Per step [B_k | A_k] as one matrix C_k (see _riccati_recursion).
    C = _scratch("C", (K, n, m + n))
    np.concatenate([B_d, A_d], axis=2, out=C)
    return _riccati_recursion(C, m, Q_d, R_d, P_f, psd_tol)


def zoh_riccati(A: np.ndarray, B: np.ndarray, dt_s: float, moving_rows: int, Q_d: np.ndarray, R_d: np.ndarray,
                P_f: np.ndarray, psd_tol: float = _DEFAULT_PSD_TOL, checked_QR: bool = False,
                then: tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray] | None = None,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`discrete_riccati` of :func:`zoh_discretize` ``(A, B, dt_s, moving_rows)``: the same ``P``, ``S``,
    ``G`` to the bit, without forming the sampled system's ``A_d`` (K, n, n) and ``B_d`` (K, n, m) apart: the
    recursion's per-step matrix ``[B_d | A_d]`` is written from the exponentials' top rows directly (its
    rows from ``moving_rows`` on are ``[0 | 0 I]``).

    Args:
        A: (K, n, n), B: (K, n, m): the continuous system per step, zero from row ``moving_rows`` on [1/s].
        dt_s, moving_rows: as :func:`zoh_discretize`'s; the rest as :func:`discrete_riccati`'s.
        then: ``(A2, B2, dt2_s, Q_d2, R_d2)``, steps that follow these ``K`` (``K2`` of them, their own hold and
            weights, ``Q_d2`` and ``R_d2`` passed :func:`check_weights`; ``P_f`` at their end): one recursion through
            both, ``P`` (K + K2 + 1, n, n), ``S`` and ``G`` (K + K2, ...), each step's arithmetic that of the two
            calls chained (the later one's ``P[0]`` the earlier one's ``P_f``), the checks and set-up once. (Where a
            Cholesky step fails, both run by LU solves, not the failing stretch alone.)

    Raises:
        ValueError: a row from ``moving_rows`` on is not zero; the rest as :func:`discrete_riccati`.
    """
    K, n, m = B.shape
    r = int(moving_rows)
    _validate_weights(Q_d, R_d, P_f, n, m, checked_QR)
    K2 = 0 if then is None else then[1].shape[0]
    stretches = ((A, B, dt_s),)
    if then is not None:
        A2, B2, dt2_s, Q_d2, R_d2 = then
        if B2.shape[1:] != (n, m) or Q_d2.shape != Q_d.shape or R_d2.shape != R_d.shape:
            raise ValueError(f"zoh_riccati: then: expected ({n}, {m}) steps and Q, R as the first's; got "
                             f"{B2.shape[1:]}, {Q_d2.shape}, {R_d2.shape}")
        stretches += ((A2, B2, dt2_s),)
    top = _zoh_top_rows_of(stretches, r, out=_scratch("zoh_rows", (K + K2, r, n + m)))
    C = _scratch("C", (K + K2, n, m + n))
    C[:, :r, :m] = top[:, :, n:]
    C[:, :r, m:] = top[:, :, :n]
    C[:, r:] = 0.0
    C.reshape(K + K2, n * (m + n))[:, r * (m + n) + m + r::m + n + 1] = 1.0      # the resting rows' identity
    return _riccati_recursion(C, m, Q_d, R_d, P_f, psd_tol, later=None if then is None else (K, then[3], then[4]))


def _cholesky_lower_gufunc():
    """``cholesky(a, out)``: the lower Cholesky factor of a float64 matrix (from its lower triangle) into ``out``,
    non-finite where ``a`` is not positive definite: numpy's LAPACK gufunc behind :func:`numpy.linalg.cholesky`
    called directly, as :func:`_lu_solve_gufunc`, else the wrapper."""
    gufunc = getattr(getattr(np.linalg, "_umath_linalg", None), "cholesky_lo", None)
    if gufunc is None:
        def wrapped(a: np.ndarray, out: np.ndarray) -> None:
            try:
                np.copyto(out, np.linalg.cholesky(a))
            except np.linalg.LinAlgError:
                out[...] = np.nan
        return wrapped
    return lambda a, out: gufunc(a, out=out, signature="d->d")


_cholesky_lower = _cholesky_lower_gufunc()


def _riccati_steps(P: np.ndarray, MM: np.ndarray, C: np.ndarray, Ct: np.ndarray, W: list[np.ndarray], m: int,
                   by_cholesky: bool) -> bool:
    """:func:`_riccati_recursion`'s steps, ``P`` (K+1, n, n) written from ``P[K]`` down and ``MM`` (K, m+n, m+n):
    ``by_cholesky``, ``P_k`` as the Schur complement ``L_22 L_22^T`` of ``M_k``'s Cholesky factor (the stack
    symmetrised at the end: numpy's product of a view with its transpose is not exactly symmetric), False (``P`` then not finite) where a factorisation failed; else by LU
    solves, ``A^T P A + Q_d - G_k^T S_k^-1 G_k`` symmetrised, a singular ``S_k`` giving non-finite entries
    (checked after) rather than raising. ``W`` (K,): each step's ``blockdiag(R_d, Q_d)`` (m+n, m+n).

    The recursion's cost is numpy's per-call overhead, not arithmetic: every array the loop touches is a view made
    before it, every result written in place."""
    K = C.shape[0]
    n = P.shape[-1]
    M_views, C_views, Ct_views, P_views = list(MM), list(C), list(Ct), list(P)
    PC = np.empty((n, m + n))
    if by_cholesky:
        MT_views = [x.T for x in M_views]
        L = np.empty((m + n, m + n))
        L22 = L[m:, m:]
        L22_T = L22.T
    else:
        S_views, G_views, AtPA_views = list(MM[:, :m, :m]), list(MM[:, :m, m:]), list(MM[:, m:, m:])
        Gt_views = [g.T for g in G_views]
        X = np.empty((m, n))          # S_k^-1 G_k
        Y = np.empty((n, n))          # G_k^T S_k^-1 G_k
        Pk = np.empty((n, n))
        Pk_T = Pk.T
    # np.dot for the 2-D products: the same BLAS call as np.matmul's (the same result to the bit, L22 L22^T by the
    # same symmetric rank-k update), without the ufunc machinery: ~0.4 us less a product, a tenth of a step.
    matmul, dot, add, subtract, multiply, cholesky = np.matmul, np.dot, np.add, np.subtract, np.multiply, _cholesky_lower
    Pn = P_views[K]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore", under="ignore"):
        for k in range(K - 1, -1, -1):
            dot(Pn, C_views[k], out=PC)
            Mk = M_views[k]
            dot(Ct_views[k], PC, out=Mk)
            add(Mk, W[k], out=Mk)
            if by_cholesky:
                cholesky(MT_views[k], L)      # M_k's transpose: its lower triangle is M_k's upper one
                Pn = P_views[k]
                dot(L22, L22_T, out=Pn)
            else:
                _solve(S_views[k], G_views[k], X)
                matmul(Gt_views[k], X, out=Y)
                subtract(AtPA_views[k], Y, out=Pk)
                Pn = P_views[k]
                add(Pk, Pk_T, out=Pn)
                multiply(Pn, 0.5, out=Pn)
    if not by_cholesky:
        return True
    if not np.isfinite(P).all():
        return False
    # Symmetrised whether or not it is already (numpy's product of a view with its transpose is a general one, not
    # exactly symmetric): an exactly symmetric entry comes out as it was (0.5 (x + x) = x).
    P_sum = _scratch("P_sym", P.shape)
    np.add(P, np.swapaxes(P, 1, 2), out=P_sum)
    np.multiply(P_sum, 0.5, out=P)
    return True


def _step_weight(Q_d: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """(m+n, m+n) ``blockdiag(R_d, Q_d)``: a step's weight on ``[u; s]`` (:func:`_riccati_recursion`)."""
    m, n = R_d.shape[0], Q_d.shape[0]
    W = np.zeros((m + n, m + n))
    W[:m, :m] = R_d
    W[m:, m:] = Q_d
    return W


def _riccati_recursion(C: np.ndarray, m: int, Q_d: np.ndarray, R_d: np.ndarray, P_f: np.ndarray,
                       psd_tol: float, later: tuple[int, np.ndarray, np.ndarray] | None = None,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`discrete_riccati`'s recursion and checks from ``C`` (K, n, m + n), step k's ``[B_k | A_k]``, the
    weights already validated; ``later`` ``(K1, Q_d2, R_d2)``: the steps from ``K1`` on weighed by those instead
    (:func:`zoh_riccati` ``then``).

    Step k forms ``M_k = C_k^T P_k+1 C_k + blockdiag(R_d, Q_d)`` (two products and one addition), which holds
    ``S_k``, ``G_k`` and ``A^T P A + Q_d``, into the stack MM. ``P_k`` is its Schur complement: by a Cholesky
    factorisation ``M_k = L L^T`` (of the upper triangle, the one ``G_k`` is in), ``P_k = L_22 L_22^T``, where
    ``L_22`` (n, n) is the trailing block (:func:`_riccati_steps`). That needs ``P_k`` positive definite, which
    ``P_k >= Q_d`` makes it whenever ``Q_d`` is (the planner's weights); where a factorisation fails (``Q_d``
    and ``P`` singular, or weights beyond the float range) the recursion is run again by LU solves, ``P_k =
    A^T P A + Q_d - G_k^T S_k^-1 G_k`` symmetrised, and checked.
    """
    K, n = C.shape[0], C.shape[1]
    P = np.empty((K + 1, n, n))
    P[K] = P_f
    Ct = _scratch("Ct", (K, m + n, n))
    np.copyto(Ct, np.swapaxes(C, 1, 2))
    W = [_step_weight(Q_d, R_d)] * K
    if later is not None:
        K1, Q_d2, R_d2 = later
        W[K1:] = [_step_weight(Q_d2, R_d2)] * (K - K1)
    MM = _scratch("MM", (K, m + n, m + n))
    factorised = _riccati_steps(P, MM, C, Ct, W, m, by_cholesky=True)
    if not factorised:
        _riccati_steps(P, MM, C, Ct, W, m, by_cholesky=False)
    S = MM[:, :m, :m]
    G = np.ascontiguousarray(MM[:, :m, m:])
    if not np.isfinite(P).all():
        bad = int(np.flatnonzero(~np.isfinite(P).reshape(K + 1, -1).all(axis=1))[-1])
        if np.isfinite(S[bad]).all():
            np.linalg.cholesky(0.5 * (S[bad] + S[bad].T))     # LinAlgError if S_k itself was singular
        raise SolverError(f"Riccati: the discrete recursion became non-finite at step {bad} of {K}: "
                          "weights beyond the float range")
    # S_k is symmetric but for the products' rounding: kept as its symmetric part, exactly symmetric (the QP's
    # Hessian; its users test that in one comparison).
    S = 0.5 * (S + np.swapaxes(S, 1, 2))
    if K and not factorised:
        # LinAlgError unless every S_k is positive definite (one batched factorisation). After the Cholesky steps it
        # is known already: S_k is M_k's leading block, so M_k's factorisation factorised it (its L_11), and the
        # symmetric part differs from that triangle by the products' rounding only (S_k >= R_d: far from singular).
        np.linalg.cholesky(S)
    # A P_k formed as L_22 L_22^T is positive semidefinite but for the product's rounding (about n eps |P_k|), far
    # within any tolerance the PSD check's Cholesky certificate admits (it decides P_f alone then).
    psd_certified = factorised and psd_tol >= _CHOLESKY_CERTIFICATE_MARGIN * n ** 3 * np.finfo(float).eps
    fails = _psd_failures(P[K:] if psd_certified else P, psd_tol) + (K if psd_certified else 0)
    if fails.size:
        k = int(fails[-1])
        raise SolverError(f"Riccati: P lost positive semidefiniteness at step {k} of {K} "
                          f"(smallest eigenvalue {np.linalg.eigvalsh(P[k])[0]:.3g})")
    return P, S, G

