"""jumpcli.plan.riccati: convergence to the algebraic Riccati solution, accuracy, stiffness and failure."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2
from jumpcli.errors import SolverError
from jumpcli.plan.linearize import IDX_OMEGA, linearize
from jumpcli.plan.riccati import (
    integrate_riccati,
    lqr_gain,
    piecewise_linear_ab,
    stiffness_rate,
    suggest_substeps,
)

MASS_KG = 9.0
INERTIA_KGM2 = np.diag([0.07, 0.26, 0.28])


def _constant(A: np.ndarray, B: np.ndarray):
    return lambda t: (A, B)


def _grid(horizon_s: float, dt_s: float = CTRL_DT_S) -> np.ndarray:
    return np.linspace(0.0, horizon_s, int(round(horizon_s / dt_s)) + 1)


def _hover_ab() -> tuple[np.ndarray, np.ndarray]:
    """SRB linearised at a level standing hover, all four feet down, weight shared equally."""
    feet = np.array([[0.19, -0.11, 0.0], [0.19, 0.11, 0.0], [-0.19, -0.11, 0.0], [-0.19, 0.11, 0.0]])
    forces = np.tile([0.0, 0.0, MASS_KG * GRAVITY_MPS2 / 4.0], (4, 1))
    return linearize(np.array([0.0, 0.0, 0.29]), np.eye(3), np.zeros(3), np.zeros(3), feet, forces,
                     np.ones(4, dtype=bool), MASS_KG, INERTIA_KGM2)


def _assert_finite_symmetric_psd(P: np.ndarray) -> None:
    assert np.all(np.isfinite(P))
    np.testing.assert_array_equal(P, np.swapaxes(P, -1, -2))
    eig_min = np.linalg.eigvalsh(P)[:, 0]
    scale = np.maximum(1.0, np.abs(P).max(axis=(1, 2)))
    assert np.all(eig_min >= -1e-10 * scale)


def _random_controllable(rng: np.random.Generator, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
    assert np.linalg.matrix_rank(ctrb) == n
    return A, B


@pytest.mark.parametrize("seed", [0, 1])
def test_long_horizon_converges_to_care_random_system(seed: int) -> None:
    """Backward from P_f = 0 over a long horizon, P(t_0) equals scipy's CARE solution."""
    rng = np.random.default_rng(seed)
    n, m = 6, 2
    A, B = _random_controllable(rng, n, m)
    L = rng.normal(size=(n, n))
    Q = L @ L.T + 0.1 * np.eye(n)
    R = np.diag(rng.uniform(0.5, 2.0, size=m))
    P_are = solve_continuous_are(A, B, Q, R)
    closed_loop = np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T) @ P_are)
    horizon_s = 40.0 / (2.0 * np.abs(closed_loop.real).min())  # ~e^-40 of the initial error left
    P = integrate_riccati(_constant(A, B), _grid(horizon_s, 0.005), Q, R, np.zeros((n, n)))
    np.testing.assert_allclose(P[0], P_are, rtol=1e-8, atol=1e-8 * np.abs(P_are).max())
    _assert_finite_symmetric_psd(P)


def test_long_horizon_converges_to_care_srb_hover_body_states() -> None:
    """The SRB at hover, body states only (feet states are uncontrollable): P(t_0) -> CARE."""
    A, B = _hover_ab()
    A, B = A[:12, :12], B[:12]
    Q = np.diag([100.0, 100.0, 100.0, 50.0, 50.0, 50.0, 10.0, 10.0, 10.0, 1.0, 1.0, 1.0])
    R = 1e-2 * np.eye(12)
    P_f = np.diag(np.full(12, 0.01))  # small against R: not stiff (see the stiff tests below)
    assert suggest_substeps(A, B, R, P_f, CTRL_DT_S) == 1
    P = integrate_riccati(_constant(A, B), _grid(6.0), Q, R, P_f)
    P_are = solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(P[0], P_are, rtol=1e-8, atol=1e-9 * np.abs(P_are).max())
    np.testing.assert_array_equal(P[-1], P_f)
    _assert_finite_symmetric_psd(P)


def test_full_srb_state_over_a_takeoff_stays_finite_symmetric_psd() -> None:
    """All 24 states (marginal, uncontrollable foot states included) over 0.24 s: P finite, symmetric, PSD."""
    A, B = _hover_ab()
    Q = np.eye(24)
    R = 1e-2 * np.eye(12)
    P_f = np.diag(np.concatenate([np.full(12, 0.01), np.full(12, 0.1)]))
    assert suggest_substeps(A, B, R, P_f, CTRL_DT_S) == 1
    P = integrate_riccati(_constant(A, B), _grid(0.24), Q, R, P_f)
    assert P.shape == (121, 24, 24)
    _assert_finite_symmetric_psd(P)


def test_rk4_matches_tight_reference_on_time_varying_system() -> None:
    """With A(t), B(t) varying, the RK4 grid solution matches solve_ivp (DOP853, tight tolerances)."""
    rng = np.random.default_rng(3)
    n, m = 5, 2
    A0, A1 = rng.normal(size=(2, n, n))
    B0, B1 = rng.normal(size=(2, n, m))

    def ab_at(t: float) -> tuple[np.ndarray, np.ndarray]:
        return A0 + np.sin(3.0 * t) * A1, B0 + np.cos(2.0 * t) * B1

    Q, R = np.eye(n), np.diag([0.5, 2.0])
    P_f = np.diag(rng.uniform(0.0, 3.0, size=n))
    t_grid = _grid(1.0)

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        P = y.reshape(n, n)
        A, B = ab_at(t)
        return -(Q + P @ A + A.T @ P - P @ B @ np.linalg.solve(R, B.T) @ P).ravel()

    ref = solve_ivp(rhs, (t_grid[-1], t_grid[0]), P_f.ravel(), method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=t_grid[::-1])
    P_ref = ref.y.T[::-1].reshape(-1, n, n)
    P = integrate_riccati(ab_at, t_grid, Q, R, P_f)
    np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-8 * np.abs(P_ref).max())


def test_substeps_converge_at_fourth_order() -> None:
    """RK4 substeps refine P with error ratio ~2^4 per halving of the step, and 2 ms is already close."""
    A, B = _hover_ab()
    Q, R = np.eye(24), 1e-2 * np.eye(12)
    P_f = 0.01 * np.eye(24)
    runs = {k: integrate_riccati(_constant(A, B), _grid(0.1), Q, R, P_f, substeps=k) for k in (1, 2, 32)}
    scale = np.abs(runs[32]).max()
    err1 = np.abs(runs[1] - runs[32]).max() / scale
    err2 = np.abs(runs[2] - runs[32]).max() / scale
    assert err1 < 1e-4
    assert 12.0 < err1 / err2 < 20.0


def _stiff_case() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """docs/method.md's failing case: angular-velocity terminal weight 5 against R = 0.01 I (N)."""
    A, B = _hover_ab()
    Q, R = np.eye(24), 1e-2 * np.eye(12)
    P_f = np.zeros((24, 24))
    P_f[IDX_OMEGA, IDX_OMEGA] = 5.0 * np.eye(3)
    return A, B, Q, R, P_f


def test_stiff_terminal_weight_diverges_without_substeps() -> None:
    """Plain RK4 at 2 ms on the stiff case raises SolverError naming substeps, not NaNs."""
    A, B, Q, R, P_f = _stiff_case()
    assert stiffness_rate(A, B, R, P_f) * CTRL_DT_S > 10.0  # far past RK4's limit of ~2.8
    with pytest.raises(SolverError, match="substeps"):
        integrate_riccati(_constant(A, B), _grid(0.05), Q, R, P_f, substeps=1)


def test_stiff_terminal_weight_handled_with_suggested_substeps() -> None:
    """With suggest_substeps the stiff case stays finite, symmetric, PSD and decays from P_f."""
    A, B, Q, R, P_f = _stiff_case()
    substeps = suggest_substeps(A, B, R, P_f, CTRL_DT_S)
    assert substeps > 1
    P = integrate_riccati(_constant(A, B), _grid(0.05), Q, R, P_f, substeps=substeps)
    _assert_finite_symmetric_psd(P)
    # The huge feedback gain drains the angular-velocity weight within a few steps.
    assert np.abs(P[-5][IDX_OMEGA, IDX_OMEGA]).max() < 0.5 * np.abs(P_f).max()
    # And the substepped solution is accurate, not merely finite.
    P_fine = integrate_riccati(_constant(A, B), _grid(0.05), Q, R, P_f, substeps=4 * substeps)
    np.testing.assert_allclose(P, P_fine, rtol=0, atol=1e-5 * np.abs(P_fine).max())


def test_loss_of_psd_raises_solver_error() -> None:
    """A step with h*s*p = 3 overshoots p' = -s p^2 below zero: SolverError, not a silent negative P."""
    A, B = np.zeros((1, 1)), np.ones((1, 1))
    Q, R = np.zeros((1, 1)), np.ones((1, 1))
    P_f = np.full((1, 1), 3.0 / CTRL_DT_S)
    with pytest.raises(SolverError, match="positive semidefinite"):
        integrate_riccati(_constant(A, B), _grid(2 * CTRL_DT_S), Q, R, P_f)


def test_non_finite_raises_solver_error() -> None:
    """A wildly unstable step overflows within a grid step: SolverError, no NaNs returned."""
    A, B = np.zeros((1, 1)), np.ones((1, 1))
    Q, R = np.zeros((1, 1)), np.ones((1, 1))
    P_f = np.full((1, 1), 100.0 * 4 / CTRL_DT_S)
    with pytest.raises(SolverError, match="non-finite"):
        integrate_riccati(_constant(A, B), _grid(CTRL_DT_S), Q, R, P_f, substeps=4)


def test_bad_arguments_raise_value_error() -> None:
    """Non-increasing grid, zero substeps, R not positive definite, P_f not PSD: ValueError."""
    A, B = np.zeros((2, 2)), np.eye(2)
    Q, R, P_f = np.eye(2), np.eye(2), np.eye(2)
    ab = _constant(A, B)
    with pytest.raises(ValueError):
        integrate_riccati(ab, np.array([0.0, 0.0, 1.0]), Q, R, P_f)
    with pytest.raises(ValueError):
        integrate_riccati(ab, _grid(0.01), Q, R, P_f, substeps=0)
    with pytest.raises(ValueError):
        integrate_riccati(ab, _grid(0.01), Q, -R, P_f)
    with pytest.raises(ValueError):
        integrate_riccati(ab, _grid(0.01), Q, R, -P_f)


def test_lqr_gain_is_care_gain_and_vectorised() -> None:
    """lqr_gain(P, B, R) = R^-1 B^T P, per sample over a leading time axis."""
    rng = np.random.default_rng(4)
    P = rng.normal(size=(3, 4, 4))
    P = P @ np.swapaxes(P, 1, 2)
    B = rng.normal(size=(3, 4, 2))
    R = np.diag([0.3, 2.0])
    K = lqr_gain(P, B, R)
    assert K.shape == (3, 2, 4)
    for k in range(3):
        np.testing.assert_allclose(K[k], np.linalg.inv(R) @ B[k].T @ P[k], atol=1e-12)
    # Closed loop of the CARE gain is stable.
    A, B1 = _random_controllable(rng, 4, 2)
    P_are = solve_continuous_are(A, B1, np.eye(4), R)
    assert np.all(np.linalg.eigvals(A - B1 @ lqr_gain(P_are, B1, R)).real < 0.0)


def test_piecewise_linear_ab_interpolates_and_holds_ends() -> None:
    """piecewise_linear_ab returns knot values at knots, the mean halfway, end values outside."""
    t = np.array([0.0, 0.02, 0.04])
    A = np.arange(3, dtype=float)[:, None, None] * np.ones((3, 2, 2))
    B = 10.0 * A[:, :, :1]
    ab = piecewise_linear_ab(t, A, B)
    np.testing.assert_allclose(ab(0.02)[0], A[1])
    np.testing.assert_allclose(ab(0.03)[0], 1.5 * np.ones((2, 2)))
    np.testing.assert_allclose(ab(0.03)[1], 15.0 * np.ones((2, 1)))
    np.testing.assert_allclose(ab(-1.0)[0], A[0])
    np.testing.assert_allclose(ab(1.0)[1], B[-1])


def test_piecewise_linear_interpolate_matches_calls_and_np_interp() -> None:
    """The vectorised interpolation equals the scalar calls bit for bit, and np.interp entry by entry."""
    rng = np.random.default_rng(5)
    t_knots = np.cumsum(rng.uniform(0.005, 0.03, size=9))
    A = rng.normal(size=(9, 3, 3))
    B = rng.normal(size=(9, 3, 2))
    ab = piecewise_linear_ab(t_knots, A, B)
    t = np.concatenate([rng.uniform(t_knots[0] - 0.01, t_knots[-1] + 0.01, size=200), t_knots, [-1.0, 1.0]])
    A_t = ab.interpolate(A, t)
    B_t = ab.interpolate(B, t)
    for i, ti in enumerate(t):
        A_i, B_i = ab(float(ti))
        np.testing.assert_array_equal(A_t[i], A_i)
        np.testing.assert_array_equal(B_t[i], B_i)
    ref = np.stack([np.interp(t, t_knots, A[:, r, c]) for r in range(3) for c in range(3)], axis=-1).reshape(-1, 3, 3)
    np.testing.assert_allclose(A_t, ref, rtol=0, atol=1e-14)


def _structured_time_varying(rng: np.random.Generator, n: int = 8, m: int = 3):
    """A(t), B(t) at knots with structural zeros like the SRB's: zero rows (not one run) in A and B."""
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    A[[2, 6, 7]] = 0.0  # rows 2, 6, 7 of A: a "velocity" row driven by B only, and two "feet" rows
    B[[0, 1, 4, 6, 7]] = 0.0  # B reaches rows 2, 3, 5 only
    return A, B


@pytest.mark.parametrize("nodes_per_block", [None, 5])
def test_piecewise_linear_path_matches_tight_reference(monkeypatch: pytest.MonkeyPatch,
                                                       nodes_per_block: int | None) -> None:
    """Through piecewise_linear_ab (its vectorised path, zero rows left out), with time-varying knots and
    substeps, also cut into many small blocks: P equals solve_ivp (DOP853) on the same interpolated plan."""
    if nodes_per_block is not None:
        monkeypatch.setattr("jumpcli.plan.riccati._NODES_PER_BLOCK", nodes_per_block)
    rng = np.random.default_rng(8)
    A0, B0 = _structured_time_varying(rng)
    n, m = B0.shape
    t_grid = _grid(0.2)
    t_knots = t_grid[::5]  # knots on grid points, as the planner's (its knots are the grid itself)
    wobble = 1.0 + 0.5 * np.sin(np.arange(t_knots.size))[:, None, None]
    A_k = A0 * wobble + np.where(A0 != 0.0, 0.3 * rng.normal(size=(t_knots.size, n, n)), 0.0)
    B_k = B0 * wobble[::-1] + np.where(B0 != 0.0, 0.3 * rng.normal(size=(t_knots.size, n, m)), 0.0)
    Q = np.diag(rng.uniform(0.5, 2.0, size=n))
    R = np.array([[1.0, 0.2, 0.0], [0.2, 0.5, 0.1], [0.0, 0.1, 2.0]])  # not diagonal
    P_f = np.diag(rng.uniform(0.0, 1.0, size=n))

    def interp(values: np.ndarray, t: float) -> np.ndarray:  # independent of jumpcli: np.interp per entry
        flat = values.reshape(values.shape[0], -1)
        return np.array([np.interp(t, t_knots, flat[:, i]) for i in range(flat.shape[1])]).reshape(values.shape[1:])

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        P = y.reshape(n, n)
        A, B = interp(A_k, t), interp(B_k, t)
        return -(Q + P @ A + A.T @ P - P @ B @ np.linalg.solve(R, B.T) @ P).ravel()

    ref = solve_ivp(rhs, (t_grid[-1], t_grid[0]), P_f.ravel(), method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=t_grid[::-1])
    P_ref = ref.y.T[::-1].reshape(-1, n, n)
    P = integrate_riccati(piecewise_linear_ab(t_knots, A_k, B_k), t_grid, Q, R, P_f, substeps=2)
    np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-8 * np.abs(P_ref).max())
    _assert_finite_symmetric_psd(P)


def test_psd_check_agrees_with_eigenvalues() -> None:
    """The batched PSD test (Cholesky certificate, eigenvalues when that fails) gives the eigenvalue verdict."""
    from jumpcli.plan.riccati import _psd_failures

    rng = np.random.default_rng(12)
    n = 24
    for tol in (1e-6, 1e-8, 1e-13):  # the last is below the certificate's reach: eigenvalues only
        mats, expect = [], []
        for scale in (1e-3, 1.0, 1e4):
            for rel in (0.0, 0.3, 0.9, 1.1, 3.0, -1.0):  # smallest eigenvalue = -rel * tol * max(1, |P|_2)
                q, _ = np.linalg.qr(rng.normal(size=(n, n)))
                eig = scale * rng.uniform(0.1, 1.0, size=n)
                eig[0] = scale
                eig[-1] = -rel * tol * max(1.0, scale)
                mats.append((q * eig) @ q.T)
                mats[-1] = 0.5 * (mats[-1] + mats[-1].T)
                e = np.linalg.eigvalsh(mats[-1])
                expect.append(not e[0] >= -tol * max(1.0, np.abs(e).max()))
        assert any(expect) and not all(expect)
        np.testing.assert_array_equal(_psd_failures(np.array(mats), tol), np.flatnonzero(expect))
        # One at a time, so that a passing Cholesky certificate alone decides where it can.
        for M, bad in zip(mats, expect):
            assert _psd_failures(M[None], tol).size == int(bad)


def _scalar_rk4(f, p: float, t_grid: np.ndarray, substeps: int):
    """Plain-float reference RK4 backward on a scalar ODE dp/dtau = f(p, t).

    Yields, after each substep, (grid step k, whether it ends on the grid, the time ``t - h`` it ends at, p).
    """
    for k in range(t_grid.size - 2, -1, -1):
        t_hi, t_lo = float(t_grid[k + 1]), float(t_grid[k])
        h = (t_hi - t_lo) / substeps
        for j in range(substeps):
            t = t_hi - j * h
            k1 = f(p, t)
            k2 = f(p + 0.5 * h * k1, t - 0.5 * h)
            k3 = f(p + 0.5 * h * k2, t - 0.5 * h)
            k4 = f(p + h * k3, t - h)
            p = p + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            yield k, j == substeps - 1, t - h, p


@pytest.mark.parametrize("nodes_per_block", [None, 4])
@pytest.mark.parametrize("piecewise", [False, True])
def test_late_failures_named_at_the_right_step(monkeypatch: pytest.MonkeyPatch, nodes_per_block: int | None,
                                               piecewise: bool) -> None:
    """A loss of PSD, and an overflow, many steps (and blocks) into the integration are reported at the time a
    plain scalar RK4 first shows them."""
    if nodes_per_block is not None:
        monkeypatch.setattr("jumpcli.plan.riccati._NODES_PER_BLOCK", nodes_per_block)
    t_grid = _grid(0.8)
    substeps = 2

    def ab(a: float, t_knots: np.ndarray, b_knots: np.ndarray):
        plan = piecewise_linear_ab(t_knots, np.full((t_knots.size, 1, 1), a), b_knots.reshape(-1, 1, 1))
        return plan if piecewise else (lambda t: plan(t))  # the vectorised path, or one call per time

    # dP/dtau = q - b(t)^2 P^2 settles at P* = sqrt(q) / b = 1000 while b = 0.1; going back past
    # t = 0.32 s b rises to 30, h * 2 b P is far past RK4's limit and P overshoots below zero.
    q = 1e4
    t_knots, b_knots = np.array([0.0, 0.3, 0.32, 0.8]), np.array([30.0, 30.0, 0.1, 0.1])
    Q, R, P_f = np.full((1, 1), q), np.ones((1, 1)), np.ones((1, 1))
    # PSD is checked on the grid (a substep may dip below zero and recover).
    k_bad, p_bad = next((k, p) for k, on_grid, _, p in _scalar_rk4(
        lambda p, t: q - np.interp(t, t_knots, b_knots) ** 2 * p * p, 1.0, t_grid, substeps)
        if on_grid and not p >= -1e-8 * max(1.0, abs(p)))
    assert t_grid.size - 1 - k_bad > 100  # not in the first steps, nor the first blocks
    with pytest.raises(SolverError, match=rf"semidefiniteness \(min eigenvalue {re.escape(f'{p_bad:.3g}')}\) "
                                          rf"at t = {t_grid[k_bad]:.4f} s"):
        integrate_riccati(ab(0.0, t_knots, b_knots), t_grid, Q, R, P_f, substeps=substeps)

    # dP/dtau = 2 a(t) P (B = 0): slow growth, then, going back past t = 0.3 s, a rate rising so fast
    # that P overflows within a few substeps, well inside a grid step.
    t_knots, a_knots = np.array([0.0, 0.3, 0.8]), np.array([3e6, 10.0, 10.0])
    Q, P_f = np.zeros((1, 1)), np.full((1, 1), 1e140)
    with np.errstate(over="ignore", invalid="ignore"):
        k_inf, t_inf = next((k, t) for k, _, t, p in _scalar_rk4(
            lambda p, t: 2 * np.interp(t, t_knots, a_knots) * p, 1e140, t_grid, substeps) if not np.isfinite(p))
    assert 0.2 < t_inf < 0.3
    # The message also gives the stiffness 2 |a| where the grid step began, at the last finite P.
    t_ok = t_grid[k_inf + 1]
    rate = 2.0 * np.interp(t_ok, t_knots, a_knots)
    plan = piecewise_linear_ab(t_knots, a_knots.reshape(-1, 1, 1), np.zeros((3, 1, 1)))
    with pytest.raises(SolverError, match=rf"non-finite at t = {t_inf:.4f} s .* at t = {t_ok:.4f} s the stiffness "
                                          rf"rate was {re.escape(f'{rate:.3g}')} 1/s"):
        integrate_riccati(plan if piecewise else (lambda t: plan(t)), t_grid, Q, R, P_f, substeps=substeps)


# --------------------------------------------------------------------------- the sampled system (discrete)

from jumpcli.plan.riccati import discrete_riccati, expm_batched, expm_top_rows, zoh_discretize, zoh_riccati  # noqa: E402


def test_expm_batched_matches_scipy() -> None:
    """The batched scaling-and-squaring exponential equals scipy.linalg.expm on matrices of every scale."""
    from scipy.linalg import expm

    rng = np.random.default_rng(3)
    M = rng.normal(size=(20, 9, 9)) * rng.uniform(1e-4, 30.0, size=(20, 1, 1))
    E = expm_batched(M)
    for m, e in zip(M, E):
        ref = expm(m)
        np.testing.assert_allclose(e, ref, rtol=1e-11, atol=1e-13 * max(1.0, np.abs(ref).max()))


def test_expm_top_rows_matches_scipy() -> None:
    """The top rows of exponentials of matrices whose other rows are zero (formed on the top-left block by
    Horner, then squared) equal scipy.linalg.expm's on matrices of every scale."""
    from scipy.linalg import expm

    rng = np.random.default_rng(5)
    r, n = 5, 9
    M = np.zeros((24, n, n))
    M[:, :r] = rng.normal(size=(24, r, n)) * rng.uniform(1e-4, 30.0, size=(24, 1, 1))
    E = expm_top_rows(M, r)
    for m, e in zip(M, E):
        ref = expm(m)
        np.testing.assert_allclose(e, ref[:r], rtol=1e-11, atol=1e-13 * max(1.0, np.abs(ref).max()))


def test_zoh_discretisation_matches_scipy() -> None:
    """zoh_discretize gives scipy.signal.cont2discrete's zero-order-hold A_d, B_d for the SRB at hover."""
    from scipy.signal import cont2discrete

    A, B = _hover_ab()
    A_d, B_d = zoh_discretize(A[None], B[None], CTRL_DT_S)
    ref = cont2discrete((A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1]))), CTRL_DT_S, method="zoh")
    np.testing.assert_allclose(A_d[0], ref[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(B_d[0], ref[1], rtol=1e-12, atol=1e-16)


def test_zoh_riccati_then_is_the_two_recursions_chained() -> None:
    """zoh_riccati with ``then`` (a later stretch with its own hold and weights) gives, to the bit, the later
    stretch's recursion from P_f followed by the earlier one's from its P_0: P, S, G stacked."""
    rng = np.random.default_rng(3)
    n, m, r = 6, 2, 4                      # the rows from r on do not move
    K1, K2 = 7, 5

    def system(K: int) -> tuple[np.ndarray, np.ndarray]:
        A, B = np.zeros((K, n, n)), np.zeros((K, n, m))
        A[:, :r], B[:, :r] = rng.normal(size=(K, r, n)), rng.normal(size=(K, r, m))
        return A, B

    (A1, B1), (A2, B2) = system(K1), system(K2)
    L = rng.normal(size=(n, n))
    Q1, R1 = L @ L.T * 0.01 + 0.01 * np.eye(n), np.diag([0.02, 0.03])
    Q2, R2 = 3.0 * Q1, 3.0 * R1
    P_f = L.T @ L
    P2, S2, G2 = zoh_riccati(A2, B2, 0.03, r, Q2, R2, P_f)
    P1, S1, G1 = zoh_riccati(A1, B1, 0.01, r, Q1, R1, P2[0])
    P, S, G = zoh_riccati(A1, B1, 0.01, r, Q1, R1, P_f, then=(A2, B2, 0.03, Q2, R2))
    assert P.shape == (K1 + K2 + 1, n, n) and S.shape == (K1 + K2, m, m) and G.shape == (K1 + K2, m, n)
    assert np.array_equal(P, np.concatenate([P1[:-1], P2]))
    assert np.array_equal(S, np.concatenate([S1, S2])) and np.array_equal(G, np.concatenate([G1, G2]))


@pytest.mark.parametrize("seed", [0, 1])
def test_discrete_long_horizon_converges_to_scipys_dare(seed: int) -> None:
    """Backward from P_f = 0 over many steps of a constant sampled system, P_0 equals scipy's discrete ARE."""
    from scipy.linalg import solve_discrete_are

    rng = np.random.default_rng(seed)
    n, m = 6, 2
    A, B = _random_controllable(rng, n, m)
    A_d, B_d = zoh_discretize(A[None], B[None], 0.01)
    L = rng.normal(size=(n, n))
    Q = (L @ L.T + 0.1 * np.eye(n)) * 0.01
    R = np.diag(rng.uniform(0.5, 2.0, size=m)) * 0.01
    K = 4000
    P, S, G = discrete_riccati(np.repeat(A_d, K, axis=0), np.repeat(B_d, K, axis=0), Q, R, np.zeros((n, n)))
    P_are = solve_discrete_are(A_d[0], B_d[0], Q, R)
    np.testing.assert_allclose(P[0], P_are, rtol=1e-7, atol=1e-9 * np.abs(P_are).max())
    _assert_finite_symmetric_psd(P)


@pytest.mark.parametrize("weights", ["definite", "semidefinite"])
@pytest.mark.parametrize("steps", ["cholesky", "lu"])
def test_discrete_recursion_is_the_batch_least_squares_optimum(weights, steps, monkeypatch) -> None:
    """On a random time-varying system the recursion's cost-to-go s0^T P_0 s0 and first command -S_0^-1 G_0 s0
    equal the optimum of the whole finite-horizon problem written out and minimised as one quadratic in u: with
    ``Q`` and ``P_f`` positive definite and with ``Q`` of rank 1 and ``P_f = 0`` (``P`` singular at the end: its
    Cholesky steps fail there and the LU ones take over), by either kind of step."""
    import jumpcli.plan.riccati as riccati

    if steps == "lu":
        lu_steps = riccati._riccati_steps

        def no_cholesky(*args, by_cholesky: bool) -> bool:     # the Cholesky steps "fail": the LU ones run
            return False if by_cholesky else lu_steps(*args, by_cholesky=False)

        monkeypatch.setattr(riccati, "_riccati_steps", no_cholesky)
    rng = np.random.default_rng(7)
    n, m, N = 4, 2, 9
    A = np.eye(n) + 0.1 * rng.normal(size=(N, n, n))
    B = 0.1 * rng.normal(size=(N, n, m))
    Lq, Lf = rng.normal(size=(n, n)), rng.normal(size=(n, n))
    Q, P_f, R = Lq @ Lq.T, Lf @ Lf.T, np.diag(rng.uniform(0.2, 1.0, size=m))
    if weights == "semidefinite":
        Q, P_f = np.outer(Lq[0], Lq[0]), np.zeros((n, n))
    P, S, G = discrete_riccati(A, B, Q, R, P_f)
    # s = Phi s0 + Gamma u over knots 0..N; cost sum_k s_k^T Q s_k (k < N) + s_N^T P_f s_N + sum u_k^T R u_k.
    Phi = np.zeros(((N + 1) * n, n))
    Gamma = np.zeros(((N + 1) * n, N * m))
    Phi[:n] = np.eye(n)
    for k in range(N):
        Phi[(k + 1) * n:(k + 2) * n] = A[k] @ Phi[k * n:(k + 1) * n]
        Gamma[(k + 1) * n:(k + 2) * n] = A[k] @ Gamma[k * n:(k + 1) * n]
        Gamma[(k + 1) * n:(k + 2) * n, k * m:(k + 1) * m] += B[k]
    Qbar = np.zeros(((N + 1) * n, (N + 1) * n))
    for k in range(N):
        Qbar[k * n:(k + 1) * n, k * n:(k + 1) * n] = Q
    Qbar[N * n:, N * n:] = P_f
    Rbar = np.kron(np.eye(N), R)
    H = Gamma.T @ Qbar @ Gamma + Rbar
    F = Gamma.T @ Qbar @ Phi
    P0_batch = Phi.T @ Qbar @ Phi - F.T @ np.linalg.solve(H, F)
    np.testing.assert_allclose(P[0], P0_batch, rtol=1e-10, atol=1e-12 * np.abs(P0_batch).max())
    s0 = rng.normal(size=n)
    u_batch = -np.linalg.solve(H, F @ s0)
    np.testing.assert_allclose(-np.linalg.solve(S[0], G[0] @ s0), u_batch[:m], rtol=1e-9, atol=1e-12)


def test_discrete_recursion_stays_finite_with_a_huge_terminal_weight() -> None:
    """The terminal weight that makes the continuous RK4 diverge at 2 ms (and needs ~100 substeps) is no
    problem for the sampled system's recursion: finite, symmetric, PSD, no substeps."""
    A, B = _hover_ab()
    n, m = A.shape[0], B.shape[1]
    Q = np.eye(n)
    R = 0.01 * np.eye(m)
    P_f = np.diag(np.r_[np.zeros(9), np.full(3, 5.0), np.zeros(n - 12)]) * 1e6
    K = 120
    A_d, B_d = zoh_discretize(np.repeat(A[None], K, axis=0), np.repeat(B[None], K, axis=0), CTRL_DT_S)
    P, _, _ = discrete_riccati(A_d, B_d, Q * CTRL_DT_S, R * CTRL_DT_S, P_f, psd_tol=1e-6)
    assert np.all(np.isfinite(P)) and suggest_substeps(A, B, R, P_f, CTRL_DT_S) > 100
    scale = np.abs(P).max()
    assert np.linalg.eigvalsh(P).min() >= -1e-6 * scale


def test_a_plan_with_stiff_tracking_weights_is_planned(robot) -> None:
    """`tracking: {final_omega: 1000}` (and 1e6), which ran for minutes with the RK4 integration, plans with the
    default discrete Riccati: finite P, and the QP's weights positive definite at every sample."""
    from jumpcli.plan.motion import motion_from_text
    from jumpcli.plan.planner import plan_motion

    for w in (1000, 1e6):
        plan = plan_motion(motion_from_text(f"name: stiff\nlanding: {{target: [0.3, 0]}}\n"
                                            f"tracking: {{final_omega: {w}}}"), robot)
        tr = plan.tracking
        assert tr.riccati == "discrete" and tr.riccati_substeps == 0 and np.all(np.isfinite(tr.P))
        assert np.linalg.eigvalsh(tr.qp_H).min() > 0.0


def test_discrete_recursion_beyond_the_float_range_raises_solver_error() -> None:
    """Weights that overflow the products give SolverError naming the step (not a warning, not non-finite P)."""
    rng = np.random.default_rng(3)
    n, m, K = 4, 2, 6
    A = np.repeat((2.0 * np.eye(n))[None], K, axis=0)
    B = 0.1 * rng.normal(size=(K, n, m))
    with pytest.raises(SolverError, match="non-finite at step"):
        discrete_riccati(A, B, np.eye(n), np.eye(m), 1e308 * np.eye(n))
