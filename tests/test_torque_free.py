"""The flight's touchdown attitude (:func:`jumpcli.control.flight.torque_free_turn_rate_body`): the plan's single rigid
body turning torque-free, against SciPy's integration of Euler's equations and the attitude, and its exact cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jumpcli.control.flight import torque_free_turn_rate_body, turns_torque_free
from jumpcli.plan import so3
from jumpcli.robots.description import bundled_robots, resolve_robot
from jumpcli.sim.measure import robot_params


def _torque_free_attitude(inertia: np.ndarray, omega: np.ndarray, t_s: float) -> np.ndarray:
    """(3, 3) the attitude after ``t_s`` from the identity: Euler's equations and ``R' = R hat(w)``, SciPy's DOP853."""
    inv = np.linalg.inv(inertia)

    def rates(_t: float, y: np.ndarray) -> np.ndarray:
        R, L = y[:9].reshape(3, 3), y[9:]
        w = inv @ L
        return np.concatenate([(R @ so3.hat(w)).ravel(), np.cross(L, w)])

    sol = solve_ivp(rates, (0.0, t_s), np.concatenate([np.eye(3).ravel(), inertia @ omega]), method="DOP853",
                    rtol=1e-12, atol=1e-12)
    return sol.y[:9, -1].reshape(3, 3)


@pytest.mark.parametrize("name", sorted(bundled_robots()))
def test_the_turn_is_the_torque_free_bodys(name: str) -> None:
    inertia = robot_params(resolve_robot(name)).inertia_body_kgm2
    rng = np.random.default_rng(5)
    for _ in range(20):
        # Flips, rolls and spins as they leave: up to 20 rad/s about any axis, over up to 0.9 s of flight.
        omega = rng.normal(size=3) * rng.choice([0.5, 5.0, 12.0])
        t_s = float(rng.uniform(0.05, 0.9))
        rate = torque_free_turn_rate_body(omega, t_s, inertia)
        got, expected = so3.exp(rate * t_s), _torque_free_attitude(inertia, omega, t_s)
        assert np.linalg.norm(so3.log(expected.T @ got)) < 1e-6


def test_a_spin_about_a_principal_axis_keeps_its_rate() -> None:
    inertia = np.diag([0.07, 0.26, 0.30])
    for axis in np.eye(3):
        # Under half a turn the rate itself; past it the same attitude (the turn's angle is read in [0, pi]).
        # (To Runge-Kutta's error: its steps of 0.05 rad make about 1e-9 of the turn.)
        rate = torque_free_turn_rate_body(-8.7 * axis, 0.3, inertia)
        np.testing.assert_allclose(rate, -8.7 * axis, rtol=0, atol=1e-7)
        rate = torque_free_turn_rate_body(-8.7 * axis, 0.9, inertia)
        np.testing.assert_allclose(so3.exp(rate * 0.9), so3.exp(-8.7 * 0.9 * axis), rtol=0, atol=1e-7)


def test_off_a_principal_axis_the_rate_of_now_mispredicts_the_turn() -> None:
    # A yaw spin (the largest axis) that left with some roll and pitch: the body wobbles about its angular
    # momentum; the rate of now, held, tips the prediction far further than the torque-free body tips.
    inertia = np.diag([0.10, 0.38, 0.43])
    omega = np.array([-3.3, 0.9, 9.6])
    t_s = 0.5
    up = np.array([0.0, 0.0, 1.0])
    torque_free = so3.exp(torque_free_turn_rate_body(omega, t_s, inertia) * t_s)
    held = so3.exp(omega * t_s)
    tilt = lambda R: float(np.degrees(np.arccos(np.clip((R @ up)[2], -1.0, 1.0))))
    assert abs(tilt(torque_free) - tilt(_torque_free_attitude(inertia, omega, t_s))) < 1e-4
    assert tilt(held) > tilt(torque_free) + 10.0


def test_no_time_left_keeps_the_rate() -> None:
    omega = np.array([0.1, -2.0, 0.3])
    for t_s in (0.0, -0.1):
        np.testing.assert_array_equal(torque_free_turn_rate_body(omega, t_s, np.diag([0.07, 0.26, 0.3])), omega)


def test_rolls_and_spins_turn_torque_free_flips_and_plain_jumps_do_not(bundled_plans: dict, robot) -> None:
    # Roll and yaw are the Mini Cheetah's smallest and largest principal axes; pitch, a flip's, is the intermediate.
    expected = {"barrel_roll": True, "spin180": True, "platform_spin_off": True, "backflip": False, "flip": False,
                "forward_jump": False, "gap_jump": False}
    for name, turns in expected.items():
        assert turns_torque_free(bundled_plans[name], robot) is turns, name
