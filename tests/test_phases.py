"""The phases of a rollout (jumpcli.control: settle, takeoff, flight, landing): the tracking loop moves to the
next phase exactly when the current one's own exit test says so, read back from the recorded state.

Without delay or noise the state the phases see is the state the rollout records, so each transition can
be checked against the record: the tick a phase ends is the first at which its condition holds.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from jumpcli.plan.planner import Plan
from jumpcli.run.rollout import PHASE_FLIGHT, PHASE_GAIT, PHASE_LANDING, PHASE_SETTLE, PHASE_TAKEOFF, Rollout
from jumpcli.run.running import RunResult, _can_run
from jumpcli.run.track import TrackOptions, run_track


@pytest.fixture(scope="module")
def forward_jump(bundled_plans: dict[str, Plan]) -> Rollout:
    return run_track(bundled_plans["forward_jump"], TrackOptions(controller="vboc"))


def _runs(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(phase code, first tick, end tick) of each run of equal codes, in order."""
    edges = np.flatnonzero(np.diff(phase)) + 1
    starts, ends = np.r_[0, edges], np.r_[edges, len(phase)]
    return [(int(phase[a]), int(a), int(b)) for a, b in zip(starts, ends)]


def test_a_static_rollout_runs_settle_takeoff_flight_landing_once_each_in_order(forward_jump: Rollout) -> None:
    """The recorded phase codes are four runs, settle, takeoff, flight, landing; the takeoff starts at takeoff_start."""
    runs = _runs(forward_jump.phase)
    assert [code for code, _, _ in runs] == [PHASE_SETTLE, PHASE_TAKEOFF, PHASE_FLIGHT, PHASE_LANDING]
    assert runs[1][1] == forward_jump.takeoff_start


def test_each_phase_ends_on_its_own_exit_test(forward_jump: Rollout) -> None:
    """Settle ends at the first tick from settle_min_s on at which the robot is still; takeoff at the first tick
    no foot is down; flight at the first tick after that with a foot down and the COM coming down; landing
    after landing_s."""
    r, tuning = forward_jump, forward_jump.tuning
    dt = r.ctrl_dt_s
    (_, _, takeoff), (_, _, liftoff), (_, _, touchdown), (_, _, end) = _runs(r.phase)
    still = ((np.linalg.norm(r.com_vel_mps, axis=1) < tuning["still_speed_mps"])
             & (np.linalg.norm(r.omega_body_radps, axis=1) < tuning["still_omega_radps"]))
    settle_min = int(round(tuning["settle_min_s"] / dt))
    assert takeoff >= settle_min and still[takeoff] and not still[settle_min:takeoff].any()
    airborne = ~r.foot_contact.any(axis=1)
    assert airborne[liftoff] and not airborne[takeoff:liftoff].any()
    landed = r.foot_contact.any(axis=1) & (r.com_vel_mps[:, 2] < 0.0)
    assert landed[touchdown] and not landed[liftoff:touchdown].any()
    assert end - touchdown == int(round(tuning["landing_s"] / dt))


def test_the_gait_takes_over_from_the_landing_at_the_first_tick_it_may(trot_gap_runs: dict[str, RunResult]) -> None:
    """A running jump runs takeoff, flight and landing as a static one does; its landing ends at the first tick
    from touchdown on (that very tick, if it may) at which the robot stands upright on two feet or more,
    touching with nothing else, and the gait follows."""
    r = trot_gap_runs["vboc"].rollout
    runs = _runs(r.phase)
    jump = [code for code, _, _ in runs].index(PHASE_TAKEOFF)
    assert [code for code, _, _ in runs[jump:]] in ([PHASE_TAKEOFF, PHASE_FLIGHT, PHASE_LANDING, PHASE_GAIT],
                                                     [PHASE_TAKEOFF, PHASE_FLIGHT, PHASE_GAIT])
    (_, liftoff, touchdown), (_, gait, _) = runs[jump + 1], runs[-1]
    landed = r.foot_contact.any(axis=1) & (r.com_vel_mps[:, 2] < 0.0)
    assert landed[touchdown] and not landed[liftoff:touchdown].any()

    def may_run(i: int) -> bool:
        return _can_run(SimpleNamespace(trunk_contact=bool(r.body_contact[i]), foot_contact=r.foot_contact[i],
                                        R_world_body=r.R_world_body[i]))

    assert may_run(gait) and not any(may_run(i) for i in range(touchdown, gait))
