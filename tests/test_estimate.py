"""The COM state estimate under observation noise (jumpcli.run.estimate, the channel's use of it)."""

from __future__ import annotations

import numpy as np
import pytest

from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2
from jumpcli.run.estimate import ComEstimator
from jumpcli.run.track import TrackOptions, TrackTuning, state_channel
from jumpcli.sim.measure import robot_params


def _ballistic(n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n)[:, None] * dt
    v0, p0 = np.array([1.0, -0.5, 3.0]), np.array([0.0, 0.0, 0.3])
    g = np.array([0.0, 0.0, -GRAVITY_MPS2])
    return p0 + v0 * t + 0.5 * g * t ** 2, v0 + g * t


def test_estimate_beats_the_noise_on_a_flight() -> None:
    """Ballistic (no ground force, the model exact): the estimate's errors are well under the observation's."""
    n, dt, sp, sv = 300, CTRL_DT_S, 0.005, 0.05
    p, v = _ballistic(n, dt)
    rng = np.random.default_rng(7)
    est = ComEstimator(dt, 9.0, sp, sv, TrackTuning().estimate_accel_std_mps2)
    errs_p, errs_v = [], []
    for k in range(n):
        zp, zv = p[k] + sp * rng.normal(size=3), v[k] + sv * rng.normal(size=3)
        ep, ev = est.update(zp, zv)
        est.command(np.zeros(3))
        if k >= 50:
            errs_p.append(ep - p[k])
            errs_v.append(ev - v[k])
    assert np.sqrt(np.mean(np.square(errs_v))) < 0.25 * sv
    assert np.sqrt(np.mean(np.square(errs_p))) < 0.5 * sp


def test_estimate_follows_the_commanded_force() -> None:
    """A constant push of the ground (m a = f + m g): the estimate follows the accelerating COM without lag."""
    n, dt, m, sv = 200, CTRL_DT_S, 9.0, 0.05
    a = np.array([3.0, 0.0, 10.0])
    f = m * (a + [0.0, 0.0, GRAVITY_MPS2])
    t = np.arange(n)[:, None] * dt
    v, p = a * t, 0.5 * a * t ** 2
    rng = np.random.default_rng(3)
    est = ComEstimator(dt, m, 0.005, sv, 2.0)
    ev = []
    for k in range(n):
        ev.append(est.update(p[k] + 0.005 * rng.normal(size=3), v[k] + sv * rng.normal(size=3))[1] - v[k])
        est.command(f)
    bias = np.mean(ev[50:], axis=0)
    assert np.all(np.abs(bias) < 0.01)


def test_no_force_model_restarts_at_the_observation() -> None:
    est = ComEstimator(CTRL_DT_S, 9.0, 0.005, 0.05, 2.0)
    est.update(np.zeros(3), np.zeros(3))
    est.command(np.zeros(3))
    est.update(np.zeros(3), np.ones(3))
    est.command(None)            # no model for the interval: the next estimate is the observation
    p, v = est.update(np.full(3, 0.5), np.full(3, 2.0))
    assert np.array_equal(p, np.full(3, 0.5)) and np.array_equal(v, np.full(3, 2.0))


def test_bad_settings() -> None:
    with pytest.raises(ValueError):
        ComEstimator(CTRL_DT_S, 9.0, 0.0, 0.0, 2.0)
    with pytest.raises(ValueError):
        ComEstimator(CTRL_DT_S, 9.0, 0.005, 0.05, 0.0)


def test_channel_estimates_only_under_com_noise() -> None:
    """No noise on the COM's position or velocity: no estimator, the controllers see the observation as before."""
    robot = robot_params()
    tuning = TrackTuning().resolved(robot)
    assert state_channel(TrackOptions(), robot, tuning, CTRL_DT_S).estimator is None
    assert state_channel(TrackOptions(noise_rot_rad=0.01), robot, tuning, CTRL_DT_S).estimator is None
    ch = state_channel(TrackOptions(noise_com_vel_mps=0.05), robot, tuning, CTRL_DT_S)
    assert isinstance(ch.estimator, ComEstimator) and ch.estimator.mass_kg == robot.mass_kg


def test_predictor_carries_a_flight_forward_exactly() -> None:
    """No ground force, a spin about a principal axis: the delayed state carried forward d ticks is the state now."""
    from jumpcli.plan import so3
    from jumpcli.run.estimate import DelayPredictor

    d, dt = 3, CTRL_DT_S
    inertia = np.diag([0.07, 0.25, 0.3])
    pred = DelayPredictor(d, dt, 9.0, inertia)
    assert not pred.ready
    for _ in range(d):
        pred.command(np.zeros((4, 3)))
    assert pred.ready
    p, v = _ballistic(d + 1, dt)
    w = np.array([0.0, -8.0, 0.0])
    R0 = so3.exp(np.array([0.3, 0.1, -0.2]))
    feet = np.zeros((4, 3))
    pp, vv, R, ww, Rt, wt = pred.predict(p[0], v[0], R0, w, R0, w, feet)
    np.testing.assert_allclose(pp, p[d], atol=1e-12)
    np.testing.assert_allclose(vv, v[d], atol=1e-12)
    np.testing.assert_allclose(ww, w, atol=1e-12)
    np.testing.assert_allclose(R, R0 @ so3.exp(w * d * dt), atol=1e-12)
    pred.command(None)              # a tick without a force model: nothing to carry the state with
    assert not pred.ready


def test_predictor_follows_the_commanded_moment() -> None:
    """A force at a foot off the COM turns the body by I^-1 (r x f) per unit time, and moves the COM by f / m."""
    from jumpcli.run.estimate import DelayPredictor

    dt, m = CTRL_DT_S, 9.0
    inertia = np.diag([0.07, 0.25, 0.3])
    pred = DelayPredictor(1, dt, m, inertia)
    f = np.zeros((4, 3))
    f[0] = [0.0, 0.0, 100.0]
    pred.command(f)
    feet = np.array([[0.2, 0.1, -0.2]] * 4)
    p, v, R, w, _, _ = pred.predict(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), feet)
    np.testing.assert_allclose(v, dt * (f.sum(axis=0) / m + [0.0, 0.0, -GRAVITY_MPS2]))
    np.testing.assert_allclose(w, dt * np.linalg.solve(inertia, np.cross(feet[0], f[0])))


def test_channel_predicts_only_with_a_delay_and_known_forces() -> None:
    """The rollout's channel: a predictor with a delay only; until every delayed tick has its commanded forces
    the delayed observation is passed on, then the prediction."""
    from jumpcli.sim.simulation import Simulation

    robot = robot_params()
    tuning = TrackTuning().resolved(robot)
    assert state_channel(TrackOptions(), robot, tuning, CTRL_DT_S).predictor is None
    channel = state_channel(TrackOptions(state_delay_ticks=2), robot, tuning, CTRL_DT_S)
    assert channel.predictor is not None and channel.predictor.delay_ticks == 2
    sim = Simulation()
    sim.reset_to_stand()
    measured, seen = [], []
    for k in range(6):
        ms = sim.state()
        measured.append(ms)
        seen.append(channel(ms))
        channel.commanded(None if k < 2 else np.zeros((4, 3)))     # from tick 2 on: no ground force
        sim.step(np.zeros(12))
    # Tick 3: ticks 1 and 2 were seen without and with a force model: the delayed state as it is.
    np.testing.assert_array_equal(seen[3].state.com_vel_world_mps, measured[1].com_vel_world_mps)
    # Tick 5: the state of tick 3, carried through ticks 3 and 4 with no ground force (falling).
    expected = measured[3].com_vel_world_mps + [0.0, 0.0, -2 * CTRL_DT_S * GRAVITY_MPS2]
    np.testing.assert_allclose(seen[5].state.com_vel_world_mps, expected, atol=1e-12)
    np.testing.assert_array_equal(seen[5].state.com_vel_world_mps, seen[5].tracking.com_vel_world_mps)
