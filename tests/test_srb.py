"""The planner's SRB dynamics against an independent numpy/scipy implementation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jumpcli.plan.euler import SEQUENCES, euler_from_rotation
from jumpcli.plan.srb import rotation_function, rotation_matrices
from jumpcli.plan.srb import srb_function


def _numpy_srb(x, feet, forces, m, I, seq):
    """x' from first principles: R from scipy, Euler rates from R^T dR/dt = w^ by finite differences."""
    p, th, v, w = x[0:3], x[3:6], x[6:9], x[9:12]
    R = Rotation.from_euler(seq.upper(), th).as_matrix()  # upper case: intrinsic, as jumpcli's sequences
    # Columns of E: body angular velocity produced by a unit rate of each Euler angle.
    E = np.empty((3, 3))
    h = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = h
        dR = (Rotation.from_euler(seq.upper(), th + d).as_matrix() - Rotation.from_euler(seq.upper(), th - d).as_matrix()) / (2 * h)
        W = R.T @ dR
        E[:, j] = [W[2, 1], W[0, 2], W[1, 0]]
    th_dot = np.linalg.solve(E, w)
    f = forces.reshape(4, 3)
    r = feet.reshape(4, 3) - p
    tau_world = np.cross(r, f).sum(axis=0)
    v_dot = f.sum(axis=0) / m + np.array([0.0, 0.0, -9.81])
    w_dot = np.linalg.solve(I, R.T @ tau_world - np.cross(w, I @ w))
    return np.concatenate([v, th_dot, v_dot, w_dot])


@pytest.mark.parametrize("seq", SEQUENCES)
def test_srb_matches_independent_numpy(seq, robot):
    """CasADi SRB dynamics equal a scipy-rotation implementation on seeded random states and inputs."""
    rng = np.random.default_rng(7)
    fn = srb_function(robot.mass_kg, robot.inertia_body_kgm2, seq)
    for _ in range(10):
        x = np.concatenate([rng.normal(0, 0.3, 3), rng.uniform(-1.2, 1.2, 3) * [1, 0.8, 1], rng.normal(0, 1, 3), rng.normal(0, 3, 3)])
        feet = rng.normal(0, 0.3, 12)
        forces = rng.normal(0, 40, 12)
        got = np.asarray(fn(x, feet, forces)).ravel()
        want = _numpy_srb(x, feet, forces, robot.mass_kg, robot.inertia_body_kgm2, seq)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("seq", SEQUENCES)
def test_euler_round_trip_matches_scipy(seq):
    """jumpcli's Euler sequences are scipy's intrinsic ones, and euler_from_rotation inverts them."""
    rng = np.random.default_rng(3)
    R_of = rotation_function(seq)
    for _ in range(20):
        th = rng.uniform(-1.4, 1.4, 3)
        R = np.asarray(R_of(th))
        np.testing.assert_allclose(R, Rotation.from_euler(seq.upper(), th).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(euler_from_rotation(R, seq), th, atol=1e-9)


@pytest.mark.parametrize("seq", SEQUENCES)
def test_euler_from_rotation_of_a_stack_is_matrix_by_matrix(seq: str) -> None:
    """A stack of rotations (..., 3, 3) gets each one's angles to the bit, near the singularity and at identity too."""
    theta = np.random.default_rng(5).uniform(-3.0, 3.0, size=(2, 17, 3))
    theta[0, 0], theta[0, 1, 1], theta[1, 2, 1] = 0.0, np.pi / 2, -np.pi / 2 + 1e-9
    R = rotation_matrices(seq, theta.reshape(-1, 3)).reshape(2, 17, 3, 3)
    one_by_one = np.array([[euler_from_rotation(r, seq) for r in rs] for rs in R])
    assert euler_from_rotation(R, seq).tobytes() == one_by_one.tobytes()


@pytest.mark.parametrize("seq", SEQUENCES)
def test_rotation_matrices_are_rotation_function_row_by_row(seq: str) -> None:
    """The mapped evaluation gives the very numbers of rotation_function called on each row (bit for bit)."""
    theta = np.random.default_rng(4).uniform(-3.0, 3.0, size=(17, 3))
    one_by_one = np.array([np.asarray(rotation_function(seq)(t)) for t in theta])
    assert np.array_equal(rotation_matrices(seq, theta), one_by_one)
