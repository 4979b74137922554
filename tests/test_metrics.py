"""jumpcli.run.metrics on synthetic records: what fails a run, in the order it happened, and what only warns."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from jumpcli.run.metrics import compute_metrics
from jumpcli.plan.terrain import Gap, Terrain, TerrainBox

N, DT = 900, 0.002
LIFTOFF, APEX, TOUCHDOWN = 100, 200, 300          # ticks of a synthetic jump: airborne 100-299
STAND_FEET = np.array([[0.19, -0.11, 0.0], [0.19, 0.11, 0.0], [-0.19, -0.11, 0.0], [-0.19, 0.11, 0.0]])


def _record(**change: Any) -> dict[str, Any]:
    """A jump in place that lands upright at tick 300, with any array or argument replaced."""
    foot = np.ones((N, 4), dtype=bool)
    foot[LIFTOFF:TOUCHDOWN] = False
    com_vel = np.zeros((N, 3))
    com_vel[:, 2] = np.where(np.arange(N) < APEX, 1.0, -1.0)
    com = np.zeros((N, 3))
    com[:, 2] = 0.29
    rec = dict(status="ok", ctrl_dt_s=DT, takeoff_start=0, foot_contact=foot, body_contact=np.zeros(N, dtype=bool),
               trunk_contact=np.zeros(N, dtype=bool), com_pos_m=com, com_vel_mps=com_vel,
               R_world_body=np.tile(np.eye(3), (N, 1, 1)), feet_m=np.tile(STAND_FEET, (N, 1, 1)),
               orientation_error_deg=np.zeros(N), saturated_joints=np.zeros(N), qp_failed=np.zeros(N, dtype=bool),
               tick_time_us=np.ones(N), target_landing_m=np.array([0.0, 0.0, 0.29]), start_com_m=np.zeros(3),
               planned_liftoff_vel_mps=np.zeros(3), wall_time_s=1.0)
    rec.update(change)
    return rec


def _strikes(ticks: slice, label: str = "HR_shank struck hurdle 'h'", x: float = 3.02) -> dict[str, Any]:
    strike = np.full(N, -1, dtype=np.int16)
    strike[ticks] = 0
    pos = np.zeros((N, 3))
    pos[:, 0] = x
    return dict(strike=strike, strike_pos_m=pos, strike_labels=(label,))


def test_the_synthetic_jump_succeeds() -> None:
    """The record the other tests change is a success: left the ground, landed upright on its feet."""
    m = compute_metrics(**_record())
    assert m.success and m.failures == () and m.failure_reason is None
    assert m.liftoff_time_s == pytest.approx(LIFTOFF * DT) and m.touchdown_time_s == pytest.approx(TOUCHDOWN * DT)


def test_a_strike_in_flight_fails_naming_what_where_when() -> None:
    """Both hind shanks on a hurdle for 44 ms in flight: a failure naming the part, the obstacle, x and t."""
    m = compute_metrics(**_record(**_strikes(slice(150, 172))))
    assert not m.success
    assert m.failure_reason == "HR_shank struck hurdle 'h' at x = 3.02 m, t = 0.300 s (flight, 44 ms in contact)"
    assert m.obstacle_strikes == (m.failure_reason,)


def test_a_strike_during_takeoff_or_at_touchdown_fails_after_touchdown_warns() -> None:
    """The same strike is a failure during takeoff and on the touchdown tick, only a warning after it."""
    takeoff = compute_metrics(**_record(**_strikes(slice(40, 45))))
    assert not takeoff.success and "(takeoff, 10 ms in contact)" in takeoff.failure_reason
    landing_on_it = compute_metrics(**_record(**_strikes(slice(TOUCHDOWN, TOUCHDOWN + 3))))
    assert not landing_on_it.success and "(at touchdown, 2 ms in contact)" in landing_on_it.failure_reason
    after = compute_metrics(**_record(**_strikes(slice(TOUCHDOWN + 5, TOUCHDOWN + 20))))
    assert after.success and after.obstacle_strikes == ()
    assert any(w.startswith("after touchdown: HR_shank struck hurdle 'h'") for w in after.warnings)


def test_touchdown_off_the_landing_surface_fails_by_how_much() -> None:
    """The target's patch starts at a gap's far edge: touching down 0.12 m before it fails and says so;
    on the patch it succeeds."""
    terrain = Terrain(gaps=(Gap("g", -0.5, 0.12),))
    region = terrain.support_patch(0.4, 0.0).as_dict()
    assert region["lo_m"] == [pytest.approx(0.12), None] and region["lo_edges"][0] == "the far edge of gap 'g'"
    short = compute_metrics(**_record(landing_region=region))
    assert not short.success and short.landing_surface_miss_m == pytest.approx(0.12)
    assert short.failure_reason.startswith("touched down 0.12 m short of the far edge of gap 'g' (x = 0.12 m)")
    com = _record()["com_pos_m"] + [0.2, 0.0, 0.0]
    feet = np.tile(STAND_FEET + [0.2, 0.0, 0.0], (N, 1, 1))
    on = compute_metrics(**_record(landing_region=region, com_pos_m=com, feet_m=feet,
                                   target_landing_m=np.array([0.2, 0.0, 0.29])))
    assert on.success and on.landing_surface_miss_m == 0.0


def test_landing_region_of_a_platform_is_its_top_and_of_a_hurdle_past_it() -> None:
    """On a platform the surface is its top (bounded on every side); past a hurdle, the ground beyond it."""
    terrain = Terrain(boxes=(TerrainBox("p", "platform", (3.0, -1.0, 0.0), (4.6, 1.0, 0.16)),
                             TerrainBox("h", "hurdle", (1.0, -1.0, 0.0), (1.04, 1.0, 0.14))))
    top = terrain.support_patch(3.3, 0.0)
    assert top.lo_m == (3.0, -1.0) and top.hi_m == (4.6, 1.0) and top.lo_edges[0] == "the edge of platform 'p'"
    past = terrain.support_patch(1.5, 0.0)
    assert past.lo_m[0] == 1.04 and past.lo_edges[0] == "the far side of hurdle 'h'"
    assert past.hi_m[0] == 3.0 and past.hi_edges[0] == "the near side of platform 'p'"
    assert not Terrain().support_patch(0.3, 0.0).bounded


def test_failures_are_in_the_order_they_happened() -> None:
    """Landed on its back (the trunk down in flight, no foot ever after): the trunk is the headline, not the
    missing touchdown found at the end of the record."""
    foot = np.ones((N, 4), dtype=bool)
    foot[LIFTOFF:] = False
    trunk = np.zeros(N, dtype=bool)
    trunk[250:] = True
    m = compute_metrics(**_record(foot_contact=foot, body_contact=trunk, trunk_contact=trunk))
    assert m.failure_reason == "the trunk touched the terrain at t = 0.500 s before any foot (it landed on its trunk)"
    assert m.failures[1].startswith("never touched down: no foot came down in the 1.60 s after liftoff")


def test_no_foot_down_at_the_judgement_is_said_so() -> None:
    """No foot on the ground 1 s after touchdown: said in words, not as an infinite distance."""
    foot = np.ones((N, 4), dtype=bool)
    foot[LIFTOFF:TOUCHDOWN] = False
    foot[TOUCHDOWN + 100:] = False
    m = compute_metrics(**_record(foot_contact=foot))
    assert m.failures == ("no foot on the ground 1 s after touchdown",)
    assert m.support_distance_m is None and m.com_over_support is False
    assert not any("inf" in f for f in m.failures)


def test_a_refused_jump_names_the_refusal() -> None:
    """A running jump the trigger refused: the reason it gives, not "never left the ground"."""
    m = compute_metrics(**_record(foot_contact=np.ones((N, 4), dtype=bool), no_jump_reason="jump refused: late"))
    assert m.failure_reason == "no jump: jump refused: late"


def _running_on(speed_mps: float, com_y_m: float = 0.0) -> dict[str, Any]:
    """After the touchdown a pronk runs on at ``speed_mps``: 0.25 s cycles, the feet down for the last 0.1 s of
    each, under where the COM is halfway through that stance; the COM ``com_y_m`` to the side of them."""
    cycle, stance = 125, 50
    t = np.arange(N)
    phase = (t - TOUCHDOWN) % cycle
    foot = np.ones((N, 4), dtype=bool)
    foot[LIFTOFF:TOUCHDOWN] = False
    after = t >= TOUCHDOWN
    foot[after & (phase < cycle - stance)] = False
    com = np.zeros((N, 3))
    com[:, 2] = 0.29
    com[after, 0] = speed_mps * (t[after] - TOUCHDOWN) * DT
    com[:, 1] = com_y_m
    mid = t - phase + cycle - stance // 2                 # the tick halfway through this cycle's stance
    feet = np.tile(STAND_FEET, (N, 1, 1))
    feet[after, :, 0] += speed_mps * (mid[after, None] - TOUCHDOWN) * DT
    return dict(foot_contact=foot, com_pos_m=com, feet_m=feet, support_window_ticks=cycle)


def test_a_gait_running_on_is_judged_by_its_cycle_mean_com() -> None:
    """Judged at the end of a pronk's flight phase (5 m/s) its COM is past its last footholds, yet while they were
    down it was above them: the landing succeeds; a COM 0.3 m to the side of the feet all cycle still fails."""
    from jumpcli.run.metrics import SUPPORT_MARGIN_M, support_distance_m

    last = _running_on(5.0)
    running = compute_metrics(**_record(**last))
    assert running.success, running.failures
    settle = TOUCHDOWN + 500
    lo = settle - 125
    feet = last["feet_m"][lo:settle + 1][last["foot_contact"][lo:settle + 1]][:, :2]
    assert support_distance_m(last["com_pos_m"][settle, :2], feet) > SUPPORT_MARGIN_M     # past them now
    aside = compute_metrics(**_record(**_running_on(5.0, com_y_m=0.3)))
    assert not aside.success and aside.failure_reason.startswith("COM not above the feet")


def test_liftoff_velocity_error_compares_the_two_liftoffs_at_one_instant() -> None:
    """A robot flying the plan's own ballistic arc that leaves the ground 12 ms after the planned liftoff (or
    12 ms before) has no liftoff velocity error: gravity's 0.12 m/s over the gap is not the tracker's."""
    v_plan = np.array([1.0, 0.0, 2.0])
    t = np.arange(N) * DT
    for late_ticks in (6, -6):
        planned = (LIFTOFF - late_ticks) * DT
        vel = np.tile(v_plan, (N, 1))
        vel[:, 2] = v_plan[2] - 9.81 * (t - planned)      # the plan's flight, before and after its liftoff
        m = compute_metrics(**_record(com_vel_mps=vel, planned_liftoff_vel_mps=v_plan,
                                      planned_liftoff_time_s=planned))
        assert m.liftoff_time_s == pytest.approx(LIFTOFF * DT)
        assert np.allclose(m.liftoff_velocity_error_mps, 0.0, atol=1e-9), m.liftoff_velocity_error_mps
        bare = compute_metrics(**_record(com_vel_mps=vel, planned_liftoff_vel_mps=v_plan))
        assert bare.liftoff_velocity_error_mps[2] == pytest.approx(-9.81 * late_ticks * DT)
