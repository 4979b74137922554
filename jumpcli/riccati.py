"""Finite-horizon continuous Riccati equation, integrated backward (method.md section 4).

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
against ``R`` makes it huge. method.md's case, an angular-velocity weight of 5 with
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
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from jumpcli.errors import SolverError

__all__ = [
    "ABFunction",
    "integrate_riccati",
    "lqr_gain",
    "stiffness_rate",
    "suggest_substeps",
    "piecewise_linear_ab",
]

ABFunction = Callable[[float], tuple[np.ndarray, np.ndarray]]
"""``t [s] -> (A (n, n), B (n, m))``, defined on the whole integration interval."""

# Real-axis stability limit of classical RK4 (h * lambda); the substep guidance keeps a margin below it.
_RK4_STABILITY_LIMIT = 2.785
_DEFAULT_SAFETY = 0.5
# PSD check: smallest eigenvalue may be this far below zero, relative to max(1, |P|_2).
_DEFAULT_PSD_TOL = 1e-8


def _validate_weights(Q: np.ndarray, R: np.ndarray, P_f: np.ndarray, n: int, m: int) -> None:
    if Q.shape != (n, n) or P_f.shape != (n, n) or R.shape != (m, m):
        raise ValueError(f"Riccati: expected Q, P_f ({n}, {n}) and R ({m}, {m}); got {Q.shape}, {P_f.shape}, {R.shape}")
    for name, M in (("Q", Q), ("P_f", P_f), ("R", R)):
        if not np.all(np.isfinite(M)) or not np.allclose(M, M.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(M).max())):
            raise ValueError(f"Riccati: {name} must be finite and symmetric")
    if np.linalg.eigvalsh(R).min() <= 0.0:
        raise ValueError("Riccati: R must be positive definite")


def _is_psd(P: np.ndarray, tol: float) -> tuple[bool, float]:
    eig = np.linalg.eigvalsh(P)
    return bool(eig[0] >= -tol * max(1.0, float(np.abs(eig).max()))), float(eig[0])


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
    after every step. See the module docstring for choosing ``substeps``.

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

    def terms(t: float) -> tuple[np.ndarray, np.ndarray]:
        """``A(t)`` and ``S(t) = B R^-1 B^T``, checked once per evaluation."""
        A, B = (np.asarray(x, dtype=float) for x in ab_at(t))
        if A.shape != (n, n) or B.shape != (n, m):
            raise ValueError(f"ab_at({t}): expected A ({n}, {n}), B ({n}, {m}); got {A.shape}, {B.shape}")
        return A, B @ np.linalg.solve(R, B.T)

    def minus_pdot(P: np.ndarray, A: np.ndarray, S: np.ndarray) -> np.ndarray:
        """``-dP/dt`` = the derivative in backward time ``tau = t_f - t``."""
        PA = P @ A
        return Q + PA + PA.T - P @ S @ P

    P_out = np.empty((t_grid.size, n, n))
    P = 0.5 * (P_f + P_f.T)
    P_out[-1] = P
    A_end, S_end = terms(float(t_grid[-1]))
    # Overflow is expected when RK4 is unstable; it is detected below and reported as SolverError.
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(t_grid.size - 2, -1, -1):
            t_hi, t_lo = float(t_grid[k + 1]), float(t_grid[k])
            h = (t_hi - t_lo) / substeps
            # Last accepted P and its A, S: the stiffness at the failure is estimated there,
            # since a diverged P says nothing about the problem.
            P_ok, A_ok, S_ok = P, A_end, S_end
            for j in range(substeps):
                t = t_hi - j * h
                A_mid, S_mid = terms(t - 0.5 * h)
                A_next, S_next = terms(t_lo if j == substeps - 1 else t - h)
                k1 = minus_pdot(P, A_end, S_end)
                k2 = minus_pdot(P + 0.5 * h * k1, A_mid, S_mid)
                k3 = minus_pdot(P + 0.5 * h * k2, A_mid, S_mid)
                k4 = minus_pdot(P + h * k3, A_next, S_next)
                P_new = P + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                P_new = 0.5 * (P_new + P_new.T)
                if not np.all(np.isfinite(P_new)):
                    raise SolverError(_divergence_message("became non-finite", t_hi, t - h, h, A_ok, S_ok, P_ok,
                                                          substeps))
                P, A_end, S_end = P_new, A_next, S_next
            ok, eig_min = _is_psd(P, psd_tol)
            if not ok:
                raise SolverError(
                    _divergence_message(f"lost positive semidefiniteness (min eigenvalue {eig_min:.3g})",
                                        t_hi, t_lo, h, A_ok, S_ok, P_ok, substeps)
                )
            P_out[k] = P
    return P_out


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


def piecewise_linear_ab(t_knots_s: np.ndarray, A_knots: np.ndarray, B_knots: np.ndarray) -> ABFunction:
    """``ab_at`` for :func:`integrate_riccati` that interpolates ``A``, ``B`` linearly between knots.

    Outside ``[t_knots[0], t_knots[-1]]`` the end values are held (RK4 midpoints never
    leave the grid, but rounding might).

    Args:
        t_knots_s: (K,) strictly increasing knot times [s].
        A_knots: (K, n, n) state matrices at the knots.
        B_knots: (K, n, m) input matrices at the knots.

    Returns:
        ``t -> (A(t), B(t))``.
    """
    t_knots = np.asarray(t_knots_s, dtype=float)
    A_knots = np.asarray(A_knots, dtype=float)
    B_knots = np.asarray(B_knots, dtype=float)
    if t_knots.ndim != 1 or A_knots.shape[0] != t_knots.size or B_knots.shape[0] != t_knots.size:
        raise ValueError("piecewise_linear_ab: knots, A and B must share their first axis")
    if t_knots.size > 1 and np.any(np.diff(t_knots) <= 0.0):
        raise ValueError("piecewise_linear_ab: knot times must be strictly increasing")

    def ab_at(t: float) -> tuple[np.ndarray, np.ndarray]:
        if t_knots.size == 1 or t <= t_knots[0]:
            return A_knots[0], B_knots[0]
        if t >= t_knots[-1]:
            return A_knots[-1], B_knots[-1]
        k = int(np.searchsorted(t_knots, t, side="right")) - 1
        w = (t - t_knots[k]) / (t_knots[k + 1] - t_knots[k])
        return (1.0 - w) * A_knots[k] + w * A_knots[k + 1], (1.0 - w) * B_knots[k] + w * B_knots[k + 1]

    return ab_at
