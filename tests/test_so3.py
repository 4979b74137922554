"""Properties of jumpcli.plan.so3, checked against scipy's Rotation and closed-form cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jumpcli.plan import so3


def _random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _assert_same_rotation_vector(phi: np.ndarray, phi_ref: np.ndarray, atol: float) -> None:
    """Equal, or both of angle pi and opposite (the same rotation)."""
    for a, b in zip(np.atleast_2d(phi), np.atleast_2d(phi_ref)):
        if np.allclose(a, b, atol=atol):
            continue
        assert np.isclose(np.linalg.norm(b), np.pi, atol=atol) and np.allclose(a, -b, atol=atol), (a, b)


def test_hat_is_cross_product_and_vee_inverts_it() -> None:
    """hat(a) @ b == a x b and vee(hat(a)) == a, batched."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 50, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", so3.hat(a), b), np.cross(a, b), atol=1e-14)
    np.testing.assert_allclose(so3.vee(so3.hat(a)), a, atol=0)


def test_exp_matches_scipy_and_is_a_rotation() -> None:
    """exp(phi) equals scipy's from_rotvec and is orthonormal with det +1, including tiny angles."""
    rng = np.random.default_rng(1)
    phi = rng.normal(size=(200, 3)) * rng.choice([1e-12, 1e-6, 1e-3, 1.0, 3.0], size=(200, 1))
    R = so3.exp(phi)
    np.testing.assert_allclose(R, Rotation.from_rotvec(phi).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)


def test_log_exp_round_trip_on_random_rotations() -> None:
    """log(exp(phi)) == phi for random phi with angle in [0, pi), and exp(log(R)) == R."""
    rng = np.random.default_rng(2)
    angles = rng.uniform(0.0, np.pi, size=500)
    angles[:20] = rng.uniform(0.0, 1e-7, size=20)
    phi = _random_unit(rng, 500) * angles[:, None]
    np.testing.assert_allclose(so3.log(so3.exp(phi)), phi, atol=1e-12)
    R = Rotation.random(300, random_state=3).as_matrix()
    np.testing.assert_allclose(so3.exp(so3.log(R)), R, atol=1e-13)


@pytest.mark.parametrize("offset", [0.0, 1e-12, 1e-9, 1e-6, 1e-4])
def test_log_near_and_at_pi(offset: float) -> None:
    """Angles within 1e-6 of pi (and exactly pi) come back with angle in [0, pi] and the right axis and sign."""
    rng = np.random.default_rng(4)
    axis = _random_unit(rng, 100)
    axis[:3] = np.eye(3)  # axis-aligned cases, where the symmetric part has zero entries
    phi = axis * (np.pi - offset)
    log_R = so3.log(so3.exp(phi))
    assert np.all(np.linalg.norm(log_R, axis=1) <= np.pi + 1e-15)
    if offset == 0.0:
        _assert_same_rotation_vector(log_R, phi, atol=1e-12)
    else:
        # The sign is determined once the angle is below pi; it must not flip.
        np.testing.assert_allclose(log_R, phi, atol=1e-10)
    np.testing.assert_allclose(so3.exp(log_R), so3.exp(phi), atol=1e-14)


def test_log_matches_scipy_as_rotvec() -> None:
    """log agrees with scipy's as_rotvec on random rotations."""
    rot = Rotation.random(300, random_state=5)
    _assert_same_rotation_vector(so3.log(rot.as_matrix()), rot.as_rotvec(), atol=1e-12)


def test_log_of_small_right_perturbation() -> None:
    """log(R^T R exp(eps^)) == eps for small eps, and log(R exp(eps^)) ~ log R + J_r^-1 eps."""
    rng = np.random.default_rng(6)
    R = Rotation.random(50, random_state=7).as_matrix()
    eps = rng.normal(size=(50, 3)) * 1e-7
    R_pert = R @ so3.exp(eps)
    np.testing.assert_allclose(so3.log(np.swapaxes(R, 1, 2) @ R_pert), eps, atol=1e-20, rtol=1e-8)
    # Stay clear of pi, where log(R) itself is discontinuous.
    phi = _random_unit(rng, 50) * rng.uniform(0.0, 2.5, size=(50, 1))
    R = so3.exp(phi)
    predicted = phi + np.einsum("nij,nj->ni", so3.right_jacobian_inv(phi), eps)
    np.testing.assert_allclose(so3.log(R @ so3.exp(eps)), predicted, atol=1e-13)


def test_yaw_error_across_wrap_is_small() -> None:
    """Yaw 179 deg against -179 deg is a 2 deg error about +z, not 358 deg."""
    R_d = so3.rot_z(np.deg2rad(179.0))
    R = so3.rot_z(np.deg2rad(-179.0))
    eta = so3.log(R_d.T @ R)
    np.testing.assert_allclose(eta, [0.0, 0.0, np.deg2rad(2.0)], atol=1e-14)
    np.testing.assert_allclose(so3.log(R.T @ R_d), [0.0, 0.0, -np.deg2rad(2.0)], atol=1e-14)


def test_right_jacobian_first_order_and_inverse() -> None:
    """exp(phi + d) ~ exp(phi) exp(J_r d) to second order, and J_r^-1 inverts J_r, incl. tiny angles."""
    rng = np.random.default_rng(8)
    phi = rng.normal(size=(40, 3)) * rng.choice([1e-9, 1e-5, 0.5, 2.0, 3.0], size=(40, 1))
    d = rng.normal(size=(40, 3)) * 1e-6
    lhs = so3.exp(phi + d)
    rhs = so3.exp(phi) @ so3.exp(np.einsum("nij,nj->ni", so3.right_jacobian(phi), d))
    np.testing.assert_allclose(lhs, rhs, atol=1e-11)
    eye = np.broadcast_to(np.eye(3), (40, 3, 3))
    np.testing.assert_allclose(so3.right_jacobian(phi) @ so3.right_jacobian_inv(phi), eye, atol=1e-12)


def test_interpolate_is_the_geodesic() -> None:
    """interpolate hits both ends, moves at constant rate along the shortest arc."""
    R0 = Rotation.random(20, random_state=9).as_matrix()
    R1 = Rotation.random(20, random_state=10).as_matrix()
    np.testing.assert_allclose(so3.interpolate(R0, R1, 0.0), R0, atol=1e-14)
    np.testing.assert_allclose(so3.interpolate(R0, R1, 1.0), R1, atol=1e-12)
    total = so3.angle(np.swapaxes(R0, 1, 2) @ R1)
    mid = so3.interpolate(R0, R1, 0.3)
    np.testing.assert_allclose(so3.angle(np.swapaxes(R0, 1, 2) @ mid), 0.3 * total, atol=1e-12)
    np.testing.assert_allclose(so3.angle(np.swapaxes(mid, 1, 2) @ R1), 0.7 * total, atol=1e-12)
    # Across the yaw wrap: halfway between 170 deg and -170 deg is 180 deg, not 0.
    half = so3.interpolate(so3.rot_z(np.deg2rad(170.0)), so3.rot_z(np.deg2rad(-170.0)), 0.5)
    np.testing.assert_allclose(half, so3.rot_z(np.pi), atol=1e-14)


def test_rotation_about_axis_matches_elementary_rotations() -> None:
    """rot_x/y/z agree with scipy's elementary rotations, right-hand rule."""
    for axis, fn in zip("xyz", (so3.rot_x, so3.rot_y, so3.rot_z)):
        for ang in (-2.0, 0.3, np.pi):
            np.testing.assert_allclose(fn(ang), Rotation.from_euler(axis, ang).as_matrix(), atol=1e-15)
    np.testing.assert_allclose(so3.rotation_about_axis([0.0, 0.0, 2.0], 0.5), so3.rot_z(0.5), atol=1e-15)


def _one_by_one(fn, batch: np.ndarray) -> np.ndarray:
    """fn applied to each leading entry of batch separately (the single-input scalar paths)."""
    return np.array([fn(x) for x in batch])


def test_exp_scalar_path_equals_vectorised() -> None:
    """exp of one (3,) vector (scalar path) equals the batched exp, at 0, around the series switch, near and past pi."""
    rng = np.random.default_rng(11)
    scales = [0.0, 1e-12, 1e-6, 0.99e-4, 1.01e-4, 1e-2, 1.0, np.pi - 1e-9, np.pi, 5.0, 20.0]
    phi = _random_unit(rng, 40 * len(scales)) * np.repeat(scales, 40)[:, None]
    phi[:3] = np.eye(3) * 1e-5
    np.testing.assert_allclose(_one_by_one(so3.exp, phi), so3.exp(phi), rtol=0, atol=1e-14)
    # Lists and integer input take the same path.
    np.testing.assert_allclose(so3.exp([0, 0, 1]), so3.rot_z(1.0), rtol=0, atol=1e-15)


def test_log_scalar_path_equals_vectorised() -> None:
    """log of one (3, 3) matrix (scalar path) equals the batched log, near 0, around both switches, near pi."""
    rng = np.random.default_rng(12)
    angles = np.concatenate([
        rng.uniform(0.0, np.pi, 200),
        10.0 ** rng.uniform(-12, -3, 100),  # across the series switch at 1e-4
        2.0 + rng.uniform(-1e-6, 1e-6, 50),  # the near-pi switch
        np.pi - 10.0 ** rng.uniform(-15, -2, 150),
    ])
    axis = _random_unit(rng, len(angles))
    axis[:3] = np.eye(3)
    axis[-3:] = np.eye(3)  # axis-aligned near pi: zero off-diagonal entries
    R = so3.exp(axis * angles[:, None])
    # Products of measured and planned attitudes are orthonormal only to rounding.
    R[::2] += 1e-12 * rng.normal(size=R[::2].shape)
    np.testing.assert_allclose(_one_by_one(so3.log, R), so3.log(R), rtol=0, atol=1e-13)


def test_log_scalar_path_at_pi_and_non_finite() -> None:
    """At exactly pi both paths give the same rotation; a non-finite matrix gives what the batched log gives."""
    rng = np.random.default_rng(13)
    axis = np.concatenate([np.eye(3), -np.eye(3), _random_unit(rng, 30)])
    R = so3.exp(axis * np.pi)
    phi = _one_by_one(so3.log, R)
    _assert_same_rotation_vector(phi, so3.log(R), atol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(phi, axis=1), np.pi, atol=1e-13)
    bad = np.eye(3)
    bad[0, 1] = np.nan
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(so3.log(bad), so3.log(bad[None])[0])
        np.testing.assert_array_equal(so3.exp(np.array([np.inf, 0.0, 0.0])), so3.exp(np.array([[np.inf, 0.0, 0.0]]))[0])


def test_angle_scalar_path_equals_vectorised() -> None:
    """angle of one (3, 3) matrix (scalar path) equals the batched angle bit for bit, near 0 and pi, off
    orthonormal by rounding; a non-finite matrix gives what the batched angle gives."""
    rng = np.random.default_rng(14)
    angles = np.concatenate([rng.uniform(0.0, np.pi, 200), 10.0 ** rng.uniform(-12, -3, 100),
                             np.pi - 10.0 ** rng.uniform(-15, -2, 100)])
    R = so3.exp(_random_unit(rng, len(angles)) * angles[:, None])
    R[::2] += 1e-12 * rng.normal(size=R[::2].shape)
    np.testing.assert_array_equal(_one_by_one(so3.angle, R), so3.angle(R))
    bad = np.eye(3)
    bad[2, 2] = np.inf
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(so3.angle(bad), so3.angle(bad[None])[0])


def test_log_rows_equals_log() -> None:
    """log_rows (one matrix as nested floats, the landing's) gives log's very numbers, near 0 and pi and off
    orthonormal by rounding; None for a non-finite matrix."""
    rng = np.random.default_rng(16)
    angles = np.concatenate([rng.uniform(0.0, np.pi, 200), 10.0 ** rng.uniform(-12, -3, 100),
                             np.pi - 10.0 ** rng.uniform(-15, -2, 100)])
    R = so3.exp(_random_unit(rng, len(angles)) * angles[:, None])
    R[::2] += 1e-12 * rng.normal(size=R[::2].shape)
    for one in R:
        np.testing.assert_array_equal(np.array(so3.log_rows(one.tolist())), so3.log(one[None])[0])
    bad = np.eye(3)
    bad[2, 2] = np.inf
    assert so3.log_rows(bad.tolist()) is None


def test_cross3_equals_numpy_cross() -> None:
    """cross3 (the plain-float cross product of the NLP's force guess and the swing legs) gives np.cross's very
    numbers, over many magnitudes."""
    rng = np.random.default_rng(15)
    for a, b in zip(rng.normal(size=(500, 3)) * 10.0 ** rng.uniform(-8, 8, (500, 1)), rng.normal(size=(500, 3))):
        np.testing.assert_array_equal(so3.cross3(a, b), np.cross(a, b))
