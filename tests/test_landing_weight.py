"""The tracker's terminal weight on the landing miss (jumpcli.plan.planner.landing_miss_weight)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.constants import GRAVITY_MPS2
from jumpcli.plan.motion import CostWeights, TrackingWeights
from jumpcli.plan.planner import Plan, landing_miss_weight, tracking_weights


def _touchdown_xy(p: np.ndarray, v: np.ndarray, z_td: float) -> np.ndarray:
    """The ballistic COM's horizontal position when it falls through ``z_td`` (closed form)."""
    T = (v[2] + math.sqrt(v[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p[2] - z_td))) / GRAVITY_MPS2
    return p[:2] + v[:2] * T


@pytest.mark.parametrize("v", [(1.2, -0.4, 2.0), (0.0, 0.0, 2.5), (1.8, 0.0, 1.1)])
def test_the_weight_is_the_squared_ballistic_miss_to_first_order(v: tuple[float, float, float]) -> None:
    """``s^T P s`` against the exact touchdown miss of the perturbed flight, for errors in every state."""
    p, v = np.array([0.1, 0.2, 0.30]), np.array(v)
    x = np.concatenate([p, np.zeros(3), v, np.zeros(3)])
    z_td, w = 0.29, 7.0
    P = landing_miss_weight(x, z_td, np.array([1.0, 0.0, 0.0]), w, 0.0)
    assert P.shape == (24, 24) and np.allclose(P, P.T)
    rng = np.random.default_rng(3)
    base = _touchdown_xy(p, v, z_td)
    for _ in range(20):
        s = rng.normal(size=24) * 1e-5
        miss = _touchdown_xy(p + s[0:3], v + s[6:9], z_td) - base
        assert s @ P @ s == pytest.approx(w * miss @ miss, rel=1e-3)
    # Attitude, spin and foot errors leave the ballistic COM alone.
    assert not P[3:6].any() and not P[9:].any()


def test_the_turn_weight_is_the_squared_turn_miss_of_the_torque_free_flight(bundled_plans: dict[str, Plan]) -> None:
    """The barrel roll's liftoff perturbed in height, roll attitude, vertical speed and roll rate: ``s^T P s``
    (turn part alone) against the turn about its axis missed at touchdown by the planner's torque-free RK4
    flight."""
    from jumpcli.plan import so3
    from jumpcli.plan.planner import _torque_free_rotation
    from jumpcli.sim.measure import robot_params

    plan = bundled_plans["barrel_roll"]
    x, R0, axis = plan.X[-1], plan.prediction.liftoff_R, plan.reference.axis_body
    z_td = float(plan.target_landing_m[2])
    inertia = robot_params(plan.spec.robot).inertia_body_kgm2

    def touchdown_R(s: np.ndarray) -> np.ndarray:
        p, v, w = x[0:3] + s[0:3], x[6:9] + s[6:9], x[9:12] + s[9:12]
        T = (v[2] + math.sqrt(v[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p[2] - z_td))) / GRAVITY_MPS2
        return _torque_free_rotation(R0 @ so3.exp(s[3:6]), w, inertia, axis, T, 1e-4)[0]

    P = landing_miss_weight(x, z_td, axis, 0.0, 3.0)
    base = touchdown_R(np.zeros(24))
    for idx in (2, 3, 8, 9):                   # height, roll attitude, vertical speed, roll rate
        s = np.zeros(24)
        s[idx] = 1e-5
        turn = float(so3.log(base.T @ touchdown_R(s)) @ axis)
        # Within 5 %: the weight holds the flight's spin, the torque-free body precesses a little (2 % on
        # the attitude row).
        assert s @ P @ s == pytest.approx(3.0 * turn ** 2, rel=5e-2), idx


def test_the_default_scores_the_landing_against_liftoff_as_the_nlp_does() -> None:
    """``landing_pos = final_pos * CostWeights.landing_pos / terminal_pos``, ``landing_rot / landing_pos`` as
    the NLP's."""
    t, c = TrackingWeights(), CostWeights()
    assert t.landing_pos == pytest.approx(t.final_pos * c.landing_pos / c.terminal_pos)
    assert t.landing_rot == pytest.approx(t.landing_pos * c.landing_rot / c.landing_pos)


def test_only_a_takeoff_ending_on_all_four_feet_weighs_its_landing(bundled_plans: dict[str, Plan]) -> None:
    """The forward jump's and the yaw spin's P_f is the diagonal plus the landing miss, the backflip's plus its
    turn missed and the tilt off its axis too (a pitch turn tips the robot over); a bound's (two feet last) is the
    diagonal."""
    from jumpcli.plan.planner import landing_tilt_weight
    from jumpcli.sim.measure import robot_params

    for name, landing, turns in (("forward_jump", True, False), ("spin180", True, False), ("backflip", True, True),
                                 ("bound_platform", False, False)):
        plan = bundled_plans[name]
        tr = plan.tracking
        tips = plan.reference.angle_total_rad != 0.0 and abs(plan.reference.axis_body[2]) < 1.0
        assert tr.contact[-1].all() == landing and tips == turns
        diagonal = tracking_weights(plan.spec.tracking)[2]
        w = plan.spec.tracking
        extra = (landing_miss_weight(plan.X[-1], float(plan.target_landing_m[2]), plan.reference.axis_body,
                                     w.landing_pos, w.landing_rot if turns else 0.0) if landing else 0.0)
        if turns:
            extra = extra + landing_tilt_weight(plan.X[-1], plan.prediction.liftoff_R, float(plan.target_landing_m[2]),
                                                plan.reference.axis_body, robot_params(plan.spec.robot).inertia_body_kgm2,
                                                w.landing_rot)
        np.testing.assert_allclose(tr.P_final, diagonal + extra, rtol=1e-12, atol=1e-12)


def test_the_tilt_weight_is_the_squared_tilt_of_the_torque_free_flight(bundled_plans: dict[str, Plan]) -> None:
    """The backflip's liftoff perturbed in roll attitude, roll rate and yaw rate: ``s^T P s`` of the tilt weight
    against the tilt off its axis at touchdown of the planner's torque-free RK4 flight (an unstable spin about the
    intermediate axis)."""
    from jumpcli.plan import so3
    from jumpcli.plan.planner import _torque_free_rotation, landing_tilt_weight
    from jumpcli.sim.measure import robot_params

    plan = bundled_plans["backflip"]
    x, R0, axis = plan.X[-1], plan.prediction.liftoff_R, plan.reference.axis_body
    z_td = float(plan.target_landing_m[2])
    inertia = robot_params(plan.spec.robot).inertia_body_kgm2
    T = (x[8] + math.sqrt(x[8] ** 2 + 2.0 * GRAVITY_MPS2 * (x[2] - z_td))) / GRAVITY_MPS2

    def touchdown_R(s: np.ndarray) -> np.ndarray:
        return _torque_free_rotation(R0 @ so3.exp(s[3:6]), x[9:12] + s[9:12], inertia, axis, T, 1e-4)[0]

    P = landing_tilt_weight(x, R0, z_td, axis, inertia, 2.0)
    base = touchdown_R(np.zeros(24))
    up = base.T @ np.array([0.0, 0.0, 1.0])
    tilt_dir = np.cross(up, axis - (axis @ up) * up)
    tilt_dir /= np.linalg.norm(tilt_dir)
    for idx in (3, 9, 11):                   # roll attitude, roll rate, yaw rate
        s = np.zeros(24)
        s[idx] = 1e-5
        tilt = float(so3.log(base.T @ touchdown_R(s)) @ tilt_dir)
        assert s @ P @ s == pytest.approx(2.0 * tilt ** 2, rel=5e-2), idx
    s = np.zeros(24)
    s[9] = 1e-5
    # The unstable spin: a roll rate error tilts the touchdown three times as much as a rigid turn at it would.
    assert abs(float(so3.log(base.T @ touchdown_R(s)) @ tilt_dir)) > 3 * T * 1e-5
    assert not P[:3].any() and not P[6:9].any() and not P[12:].any()     # position, velocity, feet: none
