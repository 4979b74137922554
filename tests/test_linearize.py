"""jumpcli.plan.linearize against finite differences of an independent nonlinear SRB model, on the manifold.

The reference below is written from the SRB equations alone (scipy's Rotation for exp
and log, no jumpcli code): the error-state derivative s' is evaluated by moving the
robot and the plan along their exact first-order curves (R exp(t w^), R_d exp(t w_d^))
and differencing the error coordinates in time; A and B are then central differences
of s' in s and du.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jumpcli.plan.linearize import (
    IDX_ETA,
    N_CONTROL,
    N_STATE,
    error_state,
    foot_control_slice,
    foot_state_slice,
    linearize,
    linearize_trajectory,
)

GRAVITY = np.array([0.0, 0.0, -9.81])
CONTACT_PATTERNS = [
    (True, True, True, True),
    (True, False, False, True),  # trot pair
    (False, False, True, True),  # hind feet only, as late in a backflip takeoff
    (False, False, False, False),  # flight
]


def _rotvec_exp(phi: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(phi).as_matrix()


def _rotvec_log(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R).as_rotvec()


def _srb_rates(p, R, v, w, feet, forces, mass, inertia):
    """Reference SRB dynamics: (p', v', w'), with R' = R w^ and feet moving with the plan."""
    torque_world = np.cross(feet - p, forces).sum(axis=0)
    v_dot = forces.sum(axis=0) / mass + GRAVITY
    w_dot = np.linalg.solve(inertia, R.T @ torque_world - np.cross(w, inertia @ w))
    return v, v_dot, w_dot


def _random_plan(rng: np.random.Generator, contact: tuple[bool, ...]) -> dict:
    """A random plan sample and robot: attitude anywhere, fast spin, plausible feet and forces."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inertia = q @ np.diag(rng.uniform([0.05, 0.2, 0.2], [0.1, 0.3, 0.3])) @ q.T
    R_d = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    p_d = rng.normal(size=3) * 0.3 + [0.0, 0.0, 0.3]
    feet_body = np.array([[0.2, -0.1, -0.25], [0.2, 0.1, -0.25], [-0.2, -0.1, -0.25], [-0.2, 0.1, -0.25]])
    feet_d = p_d + (feet_body + rng.normal(size=(4, 3)) * 0.05) @ R_d.T
    f_d = rng.normal(size=(4, 3)) * 15.0 + [0.0, 0.0, 40.0]
    return dict(
        p_d=p_d, R_d=R_d, v_d=rng.normal(size=3), w_d=rng.normal(size=3) * 3.0, feet_d=feet_d, f_d=f_d,
        contact=np.array(contact), mass=rng.uniform(8.0, 10.0), inertia=inertia,
    )


def _error_rate(plan: dict, s: np.ndarray, du: np.ndarray) -> np.ndarray:
    """s' of the nonlinear model at error state s and force error du (both about the plan)."""
    p_d, R_d, v_d, w_d, feet_d = plan["p_d"], plan["R_d"], plan["v_d"], plan["w_d"], plan["feet_d"]
    on = plan["contact"][:, None]
    p = p_d + s[0:3]
    R = R_d @ _rotvec_exp(s[3:6])
    v = v_d + s[6:9]
    w = w_d + s[9:12]
    feet = feet_d + s[12:24].reshape(4, 3)
    forces = np.where(on, plan["f_d"] + du.reshape(4, 3), 0.0)
    forces_d = np.where(on, plan["f_d"], 0.0)
    p_dot, v_dot, w_dot = _srb_rates(p, R, v, w, feet, forces, plan["mass"], plan["inertia"])
    p_d_dot, v_d_dot, w_d_dot = _srb_rates(p_d, R_d, v_d, w_d, feet_d, forces_d, plan["mass"], plan["inertia"])

    # d/dt log(R_d(t)^T R(t)) along R(t) = R exp(t w^), R_d(t) = R_d exp(t w_d^): only the
    # first derivatives of R, R_d enter, so these curves give the exact rate. Five-point
    # stencil, O(h^4).
    def eta_at(t: float) -> np.ndarray:
        return _rotvec_log((R_d @ _rotvec_exp(t * w_d)).T @ (R @ _rotvec_exp(t * w)))

    h = 1e-3
    eta_dot = (eta_at(-2 * h) - 8 * eta_at(-h) + 8 * eta_at(h) - eta_at(2 * h)) / (12 * h)
    return np.concatenate([p_dot - p_d_dot, eta_dot, v_dot - v_d_dot, w_dot - w_d_dot, np.zeros(12)])


def _jacobian(fun, x0: np.ndarray, eps: float = 1e-3) -> np.ndarray:
    """Five-point central-difference Jacobian of fun at x0."""
    cols = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = eps
        cols.append((fun(x0 - 2 * e) - 8 * fun(x0 - e) + 8 * fun(x0 + e) - fun(x0 + 2 * e)) / (12 * eps))
    return np.stack(cols, axis=1)


def _linearize(plan: dict) -> tuple[np.ndarray, np.ndarray]:
    return linearize(plan["p_d"], plan["R_d"], plan["v_d"], plan["w_d"], plan["feet_d"], plan["f_d"],
                     plan["contact"], plan["mass"], plan["inertia"])


@pytest.mark.parametrize("contact", CONTACT_PATTERNS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_b_match_manifold_finite_differences(contact: tuple[bool, ...], seed: int) -> None:
    """A and B equal the Jacobians of the nonlinear error dynamics in (dp, eta, dv, dw, dp_i), du."""
    plan = _random_plan(np.random.default_rng(seed), contact)
    A, B = _linearize(plan)
    zero_s, zero_u = np.zeros(N_STATE), np.zeros(N_CONTROL)
    # The reference plan follows the same dynamics, so the affine residual vanishes.
    np.testing.assert_allclose(_error_rate(plan, zero_s, zero_u), 0.0, atol=1e-10)
    A_fd = _jacobian(lambda s: _error_rate(plan, s, zero_u), zero_s)
    B_fd = _jacobian(lambda du: _error_rate(plan, zero_s, du), zero_u)
    scale = max(1.0, np.abs(A_fd).max())
    np.testing.assert_allclose(A, A_fd, atol=1e-9 * scale, rtol=0)
    np.testing.assert_allclose(B, B_fd, atol=1e-9 * max(1.0, np.abs(B_fd).max()), rtol=0)


def test_attitude_row_is_minus_wd_hat_plus_dw() -> None:
    """The eta row is eta' = -w_d^ eta + dw (dw = w - w_d), checked entry by entry."""
    plan = _random_plan(np.random.default_rng(3), CONTACT_PATTERNS[0])
    A, _ = _linearize(plan)
    wx, wy, wz = plan["w_d"]
    minus_wd_hat = -np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    np.testing.assert_array_equal(A[IDX_ETA, IDX_ETA], minus_wd_hat)
    np.testing.assert_array_equal(A[IDX_ETA, 9:12], np.eye(3))


def test_swing_feet_have_no_force_and_no_coupling() -> None:
    """A foot out of contact has a zero column block in B and its position error does not enter A."""
    plan = _random_plan(np.random.default_rng(4), (True, False, True, False))
    A, B = _linearize(plan)
    for i in (1, 3):
        assert not B[:, foot_control_slice(i)].any()
        assert not A[:, foot_state_slice(i)].any()
    for i in (0, 2):
        assert B[:, foot_control_slice(i)].any() and A[:, foot_state_slice(i)].any()
    # Foot states have no dynamics of their own.
    assert not A[12:].any() and not B[12:].any()


def test_error_state_zero_on_plan_and_matches_definition() -> None:
    """error_state is zero on the plan and equals [dp, log(R_d^T R), dv, w - w_d, dp_i] off it."""
    rng = np.random.default_rng(5)
    plan = _random_plan(rng, CONTACT_PATTERNS[0])
    args_d = (plan["p_d"], plan["R_d"], plan["v_d"], plan["w_d"], plan["feet_d"])
    np.testing.assert_allclose(error_state(*args_d, *args_d), 0.0, atol=1e-15)
    s = rng.normal(size=N_STATE) * 0.1
    robot = (plan["p_d"] + s[0:3], plan["R_d"] @ _rotvec_exp(s[3:6]), plan["v_d"] + s[6:9],
             plan["w_d"] + s[9:12], plan["feet_d"] + s[12:].reshape(4, 3))
    np.testing.assert_allclose(error_state(*robot, *args_d), s, atol=1e-14)


def test_error_state_vectorised_over_time() -> None:
    """error_state over a (T, ...) batch equals the per-sample values."""
    rng = np.random.default_rng(6)
    T = 7
    p, v, w, p_d, v_d, w_d = rng.normal(size=(6, T, 3))
    feet, feet_d = rng.normal(size=(2, T, 4, 3))
    R = Rotation.random(T, random_state=7).as_matrix()
    R_d = Rotation.random(T, random_state=8).as_matrix()
    batch = error_state(p, R, v, w, feet, p_d, R_d, v_d, w_d, feet_d)
    assert batch.shape == (T, N_STATE)
    for k in range(T):
        one = error_state(p[k], R[k], v[k], w[k], feet[k], p_d[k], R_d[k], v_d[k], w_d[k], feet_d[k])
        np.testing.assert_allclose(batch[k], one, atol=0)


def test_linearize_trajectory_equals_pointwise() -> None:
    """linearize_trajectory over a time axis (with time-varying contact) equals linearize per sample."""
    rng = np.random.default_rng(9)
    plans = [_random_plan(rng, CONTACT_PATTERNS[k % 4]) for k in range(5)]
    inertia, mass = plans[0]["inertia"], plans[0]["mass"]
    keys = ("p_d", "R_d", "v_d", "w_d", "feet_d", "f_d", "contact")
    stack = {key: np.stack([pl[key] for pl in plans]) for key in keys}
    A, B = linearize_trajectory(stack["p_d"], stack["R_d"], stack["v_d"], stack["w_d"], stack["feet_d"],
                                stack["f_d"], stack["contact"], mass, inertia)
    assert A.shape == (5, N_STATE, N_STATE) and B.shape == (5, N_STATE, N_CONTROL)
    for k, pl in enumerate(plans):
        A_k, B_k = linearize(pl["p_d"], pl["R_d"], pl["v_d"], pl["w_d"], pl["feet_d"], pl["f_d"],
                             pl["contact"], mass, inertia)
        np.testing.assert_allclose(A[k], A_k, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(B[k], B_k, rtol=1e-13, atol=1e-13)


def test_linearize_rejects_bad_inputs() -> None:
    """Wrong shapes, non-positive mass and a non-SPD inertia raise ValueError."""
    plan = _random_plan(np.random.default_rng(10), CONTACT_PATTERNS[0])
    good = [plan["p_d"], plan["R_d"], plan["v_d"], plan["w_d"], plan["feet_d"], plan["f_d"], plan["contact"],
            plan["mass"], plan["inertia"]]
    for index, bad in ((4, np.zeros((3, 3))), (7, 0.0), (8, -np.eye(3))):
        args = list(good)
        args[index] = bad
        with pytest.raises(ValueError):
            linearize(*args)


def test_error_state_unbatched_path_equals_batched() -> None:
    """One unbatched error_state call (its fast path) equals the batched one, attitude errors near 0 and near pi."""
    rng = np.random.default_rng(11)
    T = 60
    p, v, w, p_d, v_d, w_d = rng.normal(size=(6, T, 3))
    feet, feet_d = rng.normal(size=(2, T, 4, 3))
    R_d = Rotation.random(T, random_state=12).as_matrix()
    axis = rng.normal(size=(T, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angles = np.concatenate([10.0 ** rng.uniform(-12, -3, T // 3), rng.uniform(0.0, np.pi, T // 3),
                             np.pi - 10.0 ** rng.uniform(-12, -3, T - 2 * (T // 3))])
    R = R_d @ _rotvec_exp(axis * angles[:, None])
    batch = error_state(p, R, v, w, feet, p_d, R_d, v_d, w_d, feet_d)
    for k in range(T):
        one = error_state(p[k], R[k], v[k], w[k], feet[k], p_d[k], R_d[k], v_d[k], w_d[k], feet_d[k])
        np.testing.assert_array_equal(np.delete(one, IDX_ETA), np.delete(batch[k], IDX_ETA))
        np.testing.assert_allclose(one[IDX_ETA], batch[k, IDX_ETA], rtol=0, atol=1e-13)
    # Plain sequences are accepted on the unbatched path too.
    as_lists = [a.tolist() for a in (p[0], R[0], v[0], w[0], feet[0], p_d[0], R_d[0], v_d[0], w_d[0], feet_d[0])]
    np.testing.assert_array_equal(error_state(*as_lists), error_state(p[0], R[0], v[0], w[0], feet[0], p_d[0],
                                                                      R_d[0], v_d[0], w_d[0], feet_d[0]))


def test_error_state_rejects_bad_shapes() -> None:
    """A wrong trailing shape raises ValueError naming the argument, batched or not."""
    args = [np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), np.zeros((4, 3))] * 2
    for bad_feet in (np.zeros((3, 3)), np.zeros((2, 3, 3))):
        with pytest.raises(ValueError, match="feet_d"):
            error_state(*args[:9], bad_feet)
