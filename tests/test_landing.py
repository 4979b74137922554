"""The landing's balance (jumpcli.control.landing): its compiled NNLS gives scipy's answers and its compiled
arithmetic the wrench fit written with numpy (docs/method.md section 5, "Landing")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import nnls

from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.control import kernels
from jumpcli.control.landing import LandingBalance
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan import so3
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import MeasuredState


def test_the_nnls_is_scipys_to_rounding() -> None:
    """The compiled NNLS (jumpcli.control.kernels.nnls) on landing-shaped problems (6 + 4n rows, 4n columns, a
    regulariser block) and on random ones, cold and warm started: scipy's x to rounding, the same active set (the same
    zeros), and that set handed back for the next call."""
    rng = np.random.default_rng(3)
    for trial in range(400):
        n = 1 + trial % N_FEET
        A = rng.normal(size=(6 + 4 * n, 4 * n))
        if trial % 2:
            A[6:] = 0.1 * np.eye(4 * n)
        b = rng.normal(size=6 + 4 * n) * 100.0
        expected = nnls(A, b, maxiter=50 * 4 * n)[0]
        # cold; from the answer's own positive set; from a random guess (a start it must drop or complete)
        for guess in (np.zeros(4 * n, dtype=bool), expected > 0.0, rng.random(4 * n) < 0.5):
            x, passive = np.empty(4 * n), guess.copy()
            assert kernels.nnls(A, b, 50 * 4 * n, x, passive) == kernels.OK
            np.testing.assert_array_equal(x == 0.0, expected == 0.0)
            np.testing.assert_array_equal(passive, x > 0.0)
            np.testing.assert_allclose(x, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def _reference_forces(balance: LandingBalance, ms: MeasuredState, stance: np.ndarray) -> np.ndarray:
    """The balance forces as the numpy formulation writes them (vectors and matrices, scipy's nnls)."""
    t = balance.t
    idx = np.flatnonzero(stance)
    n = len(idx)
    feet = ms.foot_pos_world_m[idx]
    c = ms.com_pos_world_m
    gain_xy = t.landing_kp_xy if n >= 3 else 0.0
    centroid = feet.mean(axis=0)
    a = np.array([gain_xy * (centroid[0] - c[0]) - t.landing_kd_xy * ms.com_vel_world_mps[0],
                  gain_xy * (centroid[1] - c[1]) - t.landing_kd_xy * ms.com_vel_world_mps[1],
                  min(t.landing_kp_z * (centroid[2] + balance.com_height - c[2]) - t.landing_kd_z
                      * ms.com_vel_world_mps[2], t.landing_accel_max_mps2)])
    R = ms.R_world_body
    R_des = so3.exp(np.array([0.0, 0.0, math.atan2(R[1, 0], R[0, 0])]))
    alpha = t.landing_kp_rot * so3.log(R.T @ R_des) - t.landing_kd_rot * ms.omega_body_radps
    w = t.landing_torque_weight
    A = np.zeros((6 + 4 * n, 4 * n))
    A[:3] = np.tile(balance.basis, n)
    A[3:6] = w * np.hstack([so3.hat(p - c) @ balance.basis for p in feet])
    A[6:] = math.sqrt(t.landing_force_reg) * np.eye(4 * n)
    b = np.zeros(6 + 4 * n)
    b[:3] = balance.m * (a + [0.0, 0.0, GRAVITY_MPS2])
    b[3:6] = w * (R @ (balance.inertia @ alpha))
    lam, _ = nnls(A, b, maxiter=50 * 4 * n)
    f = (balance.basis @ lam.reshape(n, 4).T).T
    f *= np.minimum(1.0, t.landing_force_max_n / np.maximum(f[:, 2:], 1e-9))
    out = np.zeros((N_FEET, 3))
    out[idx] = f
    return out


@pytest.mark.parametrize("seed", range(6))
def test_the_balance_forces_are_the_numpy_formulations(seed: int) -> None:
    """Random landing states (tilted, turning, 1-4 feet down): the forces agree with the numpy formulation's to
    rounding, and only stance feet get any."""
    robot = robot_params()
    tuning = TrackTuning().resolved(robot)
    balance = LandingBalance(robot, tuning, 0.8)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        stance = rng.random(N_FEET) < 0.7
        if not stance.any():
            stance[rng.integers(N_FEET)] = True
        com = np.array([0.0, 0.0, robot.com_height_stand_m]) + 0.05 * rng.normal(size=3)
        feet = com + robot.foot_pos_stand_body_m + 0.03 * rng.normal(size=(N_FEET, 3))
        ms = MeasuredState(time_s=0.0, com_pos_world_m=com, com_vel_world_mps=rng.normal(size=3),
                           R_world_body=so3.exp(0.4 * rng.normal(size=3)), omega_body_radps=2.0 * rng.normal(size=3),
                           foot_pos_world_m=feet, joint_pos_rad=np.zeros(12), joint_vel_radps=np.zeros(12),
                           foot_contact=stance, trunk_contact=False)
        f = balance.forces(ms, stance)
        assert np.all(f[~stance] == 0.0)
        np.testing.assert_allclose(f, _reference_forces(balance, ms, stance), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("robot_name", ["mini_cheetah", "go1"])
def test_the_compiled_foot_torques_are_mujocos_bit_for_bit(robot_name: str, random_robot_states) -> None:
    """kernels.foot_forces_joint_torques (the landing's -J^T f) equals Simulation.foot_forces_joint_torques
    (MuJoCo's mj_applyFT) exactly, on random configurations and forces with zero and large components."""
    out = np.empty(12)
    states = random_robot_states
    for sim in states(robot_name, 31, 300):
        tables = sim.foot_jacobian_tables()
        rng = states.rng
        forces = rng.normal(size=(N_FEET, 3)) * rng.choice([0.0, 1.0, 30.0, 1e3], size=(N_FEET, 3))
        kernels.foot_forces_joint_torques(tables.cdof, tables.subtree_com, tables.geom_xpos, tables.foot_geom,
                                          tables.foot_root, tables.foot_radius_m, tables.leg_dofs, forces, out)
        np.testing.assert_array_equal(out, sim.foot_forces_joint_torques(forces))
