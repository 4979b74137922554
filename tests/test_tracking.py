"""Closed-loop tracking in MuJoCo (jumpcli.tracking): the bundled static motions land, VBOC beats open loop.

Each rollout costs about half a second of wall time; plans and rollouts are made once per
module and shared.
"""

from __future__ import annotations

import numpy as np
import pytest

from jumpcli.metrics import compute_metrics
from jumpcli.motion import bundled_motions, load_motion
from jumpcli.planner import Plan, plan_motion
from jumpcli.rollout import PHASE_TAKEOFF, Rollout, load_rollout, replay, save_rollout
from jumpcli.tracking import TrackOptions, run_track

# The bundled static motions (gait "stand"): what the issue asks to land with VBOC.
STATIC_MOTIONS = ("forward_jump", "spin180", "backflip", "barrel_roll", "platform_jump", "platform_spin_off",
                  "gap_jump")
# The design card's flip (defining keys only) fails with today's default weights; it joins STATIC_MOTIONS
# when the defaults land it (tests/test_cli_card.py holds a strict xfail until then).
AWAITING_DEFAULTS = ("flip",)
# A lateral shove during takeoff: 40 N for 50 ms, a fifth of the robot's weight.
PUSH = dict(push_force_n=40.0, push_direction=(0.0, 1.0, 0.0), push_start_s=0.1, push_duration_s=0.05)


@pytest.fixture(scope="module")
def plans() -> dict[str, Plan]:
    motions = bundled_motions()
    return {name: plan_motion(load_motion(motions[name])) for name in STATIC_MOTIONS}


@pytest.fixture(scope="module")
def vboc_rollouts(plans: dict[str, Plan]) -> dict[str, Rollout]:
    return {name: run_track(plan, TrackOptions(controller="vboc")) for name, plan in plans.items()}


@pytest.fixture(scope="module")
def open_loop_rollouts(plans: dict[str, Plan]) -> dict[str, Rollout]:
    return {name: run_track(plans[name], TrackOptions(controller="open-loop")) for name in ("forward_jump", "spin180")}


def test_static_motions_are_the_bundled_stand_motions() -> None:
    """The list below covers every bundled motion that starts standing (no running jump left out)."""
    stand = {name for name, path in bundled_motions().items() if load_motion(path).gait == "stand"}
    assert stand == set(STATIC_MOTIONS) | set(AWAITING_DEFAULTS)


@pytest.mark.parametrize("name", STATIC_MOTIONS)
def test_vboc_lands_every_static_motion(name: str, vboc_rollouts: dict[str, Rollout]) -> None:
    """Left the ground, touched down, trunk untouched, upright with the COM over the feet 1 s later."""
    r = vboc_rollouts[name]
    m = r.metrics
    assert r.status == "ok", r.status_message
    assert m.success, m.failures
    assert m.left_ground and m.touched_down and not m.trunk_contact
    assert m.upright and m.tilt_deg <= 30.0
    assert m.com_over_support
    assert m.qp_failures == 0


@pytest.mark.parametrize("name", STATIC_MOTIONS)
def test_vboc_lands_near_the_target(name: str, vboc_rollouts: dict[str, Rollout]) -> None:
    """Within 5 cm of the planned landing point (horizontally)."""
    assert vboc_rollouts[name].metrics.landing_error_horizontal_m < 0.05


def test_vboc_beats_open_loop_on_the_forward_jump(vboc_rollouts: dict[str, Rollout],
                                                   open_loop_rollouts: dict[str, Rollout]) -> None:
    vboc, ol = vboc_rollouts["forward_jump"].metrics, open_loop_rollouts["forward_jump"].metrics
    assert vboc.landing_error_pct is not None and ol.landing_error_pct is not None
    assert vboc.landing_error_pct < 10.0
    assert vboc.landing_error_pct < 0.6 * ol.landing_error_pct


def test_vboc_beats_open_loop_on_the_spin(vboc_rollouts: dict[str, Rollout],
                                          open_loop_rollouts: dict[str, Rollout]) -> None:
    """The spin lands in place: compare the horizontal landing error in metres."""
    vboc, ol = vboc_rollouts["spin180"].metrics, open_loop_rollouts["spin180"].metrics
    assert vboc.landing_error_pct is None          # no jump distance to divide by
    assert vboc.landing_error_horizontal_m < ol.landing_error_horizontal_m


def test_open_loop_applies_the_planned_forces_only(open_loop_rollouts: dict[str, Rollout]) -> None:
    """During takeoff the open-loop command is the plan's force, whatever the state (no feedback)."""
    r = open_loop_rollouts["forward_jump"]
    takeoff = r.phase == PHASE_TAKEOFF
    assert takeoff.sum() > 100
    np.testing.assert_array_equal(r.forces_cmd_n[takeoff], r.forces_planned_n[takeoff])


def test_pushed_forward_jump_still_lands_with_vboc(plans: dict[str, Plan]) -> None:
    """A 40 N lateral shove during takeoff: VBOC still lands, near the target; open loop is thrown off."""
    plan = plans["forward_jump"]
    vboc = run_track(plan, TrackOptions(controller="vboc", **PUSH))
    ol = run_track(plan, TrackOptions(controller="open-loop", **PUSH))
    assert float(np.abs(vboc.push_force_n).max()) == pytest.approx(40.0)
    assert vboc.metrics.success, vboc.metrics.failures
    assert vboc.metrics.landing_error_horizontal_m < 0.06
    ol_m = ol.metrics
    assert (not ol_m.success) or ol_m.landing_error_horizontal_m > 2.0 * vboc.metrics.landing_error_horizontal_m


def test_saved_rollout_replays_to_the_same_touchdown(vboc_rollouts: dict[str, Rollout], tmp_path) -> None:
    """Saved, loaded and re-simulated from its torques, a rollout touches down where it did."""
    r = vboc_rollouts["forward_jump"]
    loaded = load_rollout(save_rollout(r, tmp_path / "fwd.npz"))
    assert loaded.metrics.success == r.metrics.success
    np.testing.assert_array_equal(loaded.trunk_contact, r.trunk_contact)
    np.testing.assert_allclose(loaded.metrics.touchdown_com_m, r.metrics.touchdown_com_m, rtol=0, atol=0)
    again = replay(loaded)
    td = r.takeoff_start + int(round(r.metrics.touchdown_time_s / r.ctrl_dt_s))
    assert again.touchdown_tick == td
    np.testing.assert_allclose(again.touchdown_com_m, r.metrics.touchdown_com_m, rtol=0, atol=1e-9)


def test_trunk_contact_fails_leg_contact_warns() -> None:
    """Success counts the trunk's contacts only; a shank or thigh touching is scored apart, as a warning."""
    n, dt = 900, 0.002
    foot = np.ones((n, 4), dtype=bool)
    foot[100:300] = False                      # airborne from tick 100 to 299
    vz = np.where(np.arange(n) < 200, 1.0, -1.0)
    com = np.zeros((n, 3))
    com[:, 2] = 0.29
    com_vel = np.zeros((n, 3))
    com_vel[:, 2] = vz
    feet = np.tile(np.array([[0.19, -0.11, 0.0], [0.19, 0.11, 0.0], [-0.19, -0.11, 0.0], [-0.19, 0.11, 0.0]]), (n, 1, 1))
    R = np.tile(np.eye(3), (n, 1, 1))
    body = np.zeros(n, dtype=bool)
    body[310:315] = True                       # a shank grazes the ground after touchdown
    common = dict(status="ok", ctrl_dt_s=dt, takeoff_start=0, foot_contact=foot, body_contact=body,
                  com_pos_m=com, com_vel_mps=com_vel, R_world_body=R, feet_m=feet,
                  orientation_error_deg=np.zeros(n), saturated_joints=np.zeros(n), qp_failed=np.zeros(n, dtype=bool),
                  tick_time_us=np.ones(n), target_landing_m=np.array([0.0, 0.0, 0.29]), start_com_m=np.zeros(3),
                  planned_liftoff_vel_mps=np.zeros(3), wall_time_s=1.0)
    leg = compute_metrics(trunk_contact=np.zeros(n, dtype=bool), **common)
    assert leg.success and leg.body_contact and leg.leg_contact and not leg.trunk_contact
    assert leg.leg_contact_time_s == pytest.approx(310 * dt)
    assert leg.warnings and not leg.failures
    trunk = compute_metrics(trunk_contact=body, **common)
    assert not trunk.success and trunk.trunk_contact and not trunk.leg_contact
    assert any("trunk" in f for f in trunk.failures)
    # A record without the trunk flag (older files): every non-foot contact counts as the trunk's.
    assert not compute_metrics(**common).success
