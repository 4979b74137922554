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


def test_a_pronk_lifts_off_within_reach_of_its_last_stance(robot):
    """A running takeoff from all four feet (the bundled pronk) lifts off on the least l_max of its last stance's
    reference footholds (their mean to the level hips' mean), which its push alone would overshoot; it flies the
    push's own flight time onto the target, and its footholds stay put from mid-stance (the NLP's guess) on."""
    from jumpcli.plan.reference import vertical_profile

    spec = resolve(load_motion(bundled_motions()["pronk_jump"]), robot)[0]
    ref = build_reference(spec, robot)
    K = spec.takeoff.intervals
    k_td = int(np.flatnonzero(spec.contacts.all(axis=1))[0])         # the four feet's touchdown
    feet = ref.feet_ref_world_m[(k_td + K - 1) // 2:]
    np.testing.assert_array_equal(feet, np.broadcast_to(feet[0], feet.shape))
    hips_mean = ref.liftoff_pos_m + robot.hip_pos_body_m.mean(axis=0)
    l_max = float(np.min(robot.leg_reach_max_m))
    assert math.isclose(float(np.linalg.norm(hips_mean - feet[0].mean(axis=0))), l_max, rel_tol=1e-9)
    z_push = vertical_profile(spec.contacts, spec.takeoff.dt_s, spec.reference.beta, spec.reference.gamma,
                              spec.physics.f_max_n, robot.mass_kg, 0.0, float(ref.x0[2]))[2][K]
    assert z_push > ref.liftoff_pos_m[2] + 0.05
    # The push's own flight time: from the authored push's liftoff to the touchdown height.
    v_push = vertical_profile(spec.contacts, spec.takeoff.dt_s, spec.reference.beta, spec.reference.gamma,
                              spec.physics.f_max_n, robot.mass_kg, 0.0, float(ref.x0[2]))[1][K]
    z_td = float(ref.target_com_world_m[2])
    flight = (v_push + math.sqrt(v_push**2 + 2 * G * (z_push - z_td))) / G
    assert math.isclose(ref.flight_time_s, flight, rel_tol=1e-6)


@pytest.mark.parametrize("name", ["trot_gap", "bound_platform"])
def test_a_two_foot_running_liftoff_keeps_its_own_push(name, robot):
    """A running takeoff lifting off from two feet keeps the motion's own push: brought within their reach the
    trot's tracked landing overshot its plan (see the module docstring)."""
    from jumpcli.plan.reference import vertical_profile

    spec = resolve(load_motion(bundled_motions()[name]), robot)[0]
    ref = build_reference(spec, robot)
    z = vertical_profile(spec.contacts, spec.takeoff.dt_s, spec.reference.beta, spec.reference.gamma,
                         spec.physics.f_max_n, robot.mass_kg, 0.0, float(ref.x0[2]))[2]
    np.testing.assert_allclose(ref.x_ref[:, 2], z, atol=1e-12)
