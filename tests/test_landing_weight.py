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
    P = landing_miss_weight(x, z_td, w)
    assert P.shape == (24, 24) and np.allclose(P, P.T)
    rng = np.random.default_rng(3)
    base = _touchdown_xy(p, v, z_td)
    for _ in range(20):
        s = rng.normal(size=24) * 1e-5
        miss = _touchdown_xy(p + s[0:3], v + s[6:9], z_td) - base
        assert s @ P @ s == pytest.approx(w * miss @ miss, rel=1e-3)
    # Attitude, spin and foot errors leave the ballistic COM alone.
    assert not P[3:6].any() and not P[9:].any()


def test_the_default_scores_the_landing_against_liftoff_as_the_nlp_does() -> None:
    """``landing_pos = final_pos * CostWeights.landing_pos / CostWeights.terminal_pos``."""
    t, c = TrackingWeights(), CostWeights()
    assert t.landing_pos == pytest.approx(t.final_pos * c.landing_pos / c.terminal_pos)


def test_only_a_takeoff_ending_on_all_four_feet_weighs_its_landing(bundled_plans: dict[str, Plan]) -> None:
    """The forward jump's P_f is the diagonal plus the landing miss; a bound's (two feet last) the diagonal."""
    for name, landing in (("forward_jump", True), ("bound_platform", False)):
        plan = bundled_plans[name]
        tr = plan.tracking
        assert tr.contact[-1].all() == landing
        diagonal = tracking_weights(plan.spec.tracking)[2]
        extra = (landing_miss_weight(plan.X[-1], float(plan.target_landing_m[2]), plan.spec.tracking.landing_pos)
                 if landing else 0.0)
        np.testing.assert_allclose(tr.P_final, diagonal + extra, rtol=1e-12, atol=1e-12)
