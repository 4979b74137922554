"""Properties of the reference trajectory (docs/method.md sec. 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.errors import InfeasibleError
from jumpcli.plan.motion import bundled_motions, load_motion, motion_from_text
from jumpcli.plan.choices import resolve
from jumpcli.plan.reference import build_reference

G = 9.81


@pytest.mark.parametrize("name", sorted(bundled_motions()))
def test_flight_parabola_lands_on_target(name, robot):
    """The projectile from the reference liftoff state reaches the landing target at the touchdown height."""
    ref = build_reference(resolve(load_motion(bundled_motions()[name]), robot)[0], robot)
    p, v, dT = ref.liftoff_pos_m, ref.liftoff_vel_mps, ref.flight_time_s
    landed = p + v * dT + 0.5 * np.array([0.0, 0.0, -G]) * dT**2
    np.testing.assert_allclose(landed, ref.target_com_world_m, atol=1e-9)
    assert dT > 0


@pytest.mark.parametrize("name", sorted(bundled_motions()))
def test_reference_rotation_totals_the_asked_angle(name, robot):
    """Takeoff rotation plus liftoff rate times flight time equals the motion's total angle."""
    spec = resolve(load_motion(bundled_motions()[name]), robot)[0]
    ref = build_reference(spec, robot)
    dt = spec.takeoff.dt_s
    omega_axis = ref.x_ref[:, 9:12] @ ref.axis_body
    theta_lo = dt * omega_axis[:-1].sum()
    total = theta_lo + omega_axis[-1] * ref.flight_time_s
    assert math.isclose(total, math.radians(spec.rotation.angle_deg), abs_tol=1e-9)


@pytest.mark.parametrize("name", ["forward_jump", "trot_gap"])
def test_reference_moves_as_the_nlp_steps(name, robot):
    """The reference COM moves exactly under each interval's constant acceleration, as the NLP's COM steps do:
    p_{k+1} = p_k + dt v_k + dt^2/2 a_k with a_k = (v_{k+1} - v_k) / dt."""
    spec = resolve(load_motion(bundled_motions()[name]), robot)[0]
    ref = build_reference(spec, robot)
    dt = spec.takeoff.dt_s
    a = np.diff(ref.x_ref[:, 6:9], axis=0) / dt
    np.testing.assert_allclose(ref.x_ref[1:, 0:3], ref.x_ref[:-1, 0:3] + dt * ref.x_ref[:-1, 6:9] + 0.5 * dt * dt * a,
                               atol=1e-12)


def test_reference_forces_balance_the_acceleration(robot):
    """The reference forces sum to m (a - g) over the feet that are down, and vanish in swing."""
    spec = resolve(load_motion(bundled_motions()["trot_gap"]), robot)[0]
    ref = build_reference(spec, robot)
    dt = spec.takeoff.dt_s
    a = np.diff(ref.x_ref[:, 6:9], axis=0) / dt
    f_sum = ref.f_ref_world_n.sum(axis=1)
    np.testing.assert_allclose(f_sum, robot.mass_kg * (a - np.array([0, 0, -G])), atol=1e-9)
    assert np.all(ref.f_ref_world_n[~ref.contacts] == 0.0)


def test_default_paper_profile_gives_expected_liftoff(robot):
    """With beta -0.1, gamma 0.45 a static jump lifts off at ~1.6 m/s and rises during takeoff."""
    ref = build_reference(motion_from_text("name: hop"), robot)
    assert 1.3 < ref.liftoff_vel_mps[2] < 2.0
    assert ref.liftoff_pos_m[2] > ref.x0[2]


def test_unreachable_height_is_infeasible(robot):
    """A landing higher than the reference apex is refused with the field named."""
    with pytest.raises(InfeasibleError, match="landing.target"):
        build_reference(motion_from_text("name: high\nlanding: {target: [0.2, 0.0, 1.5]}"), robot)


def test_friction_limit_is_infeasible(robot):
    """A target needing more horizontal push than mu allows is refused, naming the field."""
    with pytest.raises(InfeasibleError, match="physics.mu"):
        build_reference(motion_from_text("name: far\nlanding: {target: [2.5, 0.0]}\nphysics: {mu: 0.3}"), robot)
