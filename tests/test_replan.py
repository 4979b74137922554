"""vboc-replan (issue 13, section 2): VBOC on a plan re-solved from the measured state through the takeoff, the
replan's time charged; late replans dropped, failed ones keeping the plan; the record in the rollout and batch."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.cli import app
from jumpcli.control.replan import ReplanningVBOC, ReplanSettings
from jumpcli.control.takeoff import TrackingState, VBOCController
from jumpcli.errors import InputError, PlanFileError
from jumpcli.plan.planner import Plan
from jumpcli.run.rollout import Rollout, load_rollout, rollout_summary, save_rollout
from jumpcli.run.track import TrackOptions, make_controller, run_track

runner = CliRunner()
# Replans at 50 Hz charged nothing but their (real) solves: reproducible whatever the machine's load.
FREE = {"controller": "vboc-replan", "replan_rate_hz": 50.0, "replan_clock": "none"}


@pytest.fixture(scope="module")
def plan(bundled_plans: dict[str, Plan]) -> Plan:
    return bundled_plans["forward_jump"]


@pytest.fixture(scope="module")
def runs(plan: Plan) -> dict[str, Rollout]:
    """forward_jump tracked by vboc and by vboc-replan, nominal and with the simulated robot 15 % heavier."""
    return {"vboc": run_track(plan, TrackOptions(controller="vboc")),
            "replan": run_track(plan, TrackOptions(**FREE)),
            "vboc heavy": run_track(plan, TrackOptions(controller="vboc", mass_scale=1.15)),
            "replan heavy": run_track(plan, TrackOptions(**FREE, mass_scale=1.15))}


def test_replans_run_at_the_rate_asked_and_the_jump_lands(runs: dict[str, Rollout], plan: Plan) -> None:
    """vboc-replan lands the forward jump; it replans every 1/rate s of takeoff until MIN_REPLAN_INTERVALS
    intervals are left, each replan a real solve (iterations, a new plan predicting a touchdown near
    the target) that took over."""
    r = runs["replan"]
    assert r.status == "ok" and r.metrics.success and r.controller == "vboc-replan"
    times = [x["t_s"] for x in r.replans]
    from jumpcli.control.replan import MIN_REPLAN_INTERVALS

    last_s = float(plan.reference.t_knots_s[-1 - MIN_REPLAN_INTERVALS])   # the last replan's knot
    assert np.allclose(times, np.arange(0.02, last_s + 1e-9, 0.02))                  # 50 Hz, to it
    accepted = [x for x in r.replans if x["status"] == "accepted"]
    assert len(accepted) > 0.8 * len(times)
    assert all(x["iterations"] > 0 and x["cpu_ms"] > 0.0 and x["used_from_s"] is not None for x in accepted)
    target = plan.reference.target_com_world_m
    assert all(np.linalg.norm(np.subtract(x["landing_m"], target)[:2]) < 0.02 for x in accepted)
    summary = rollout_summary(r)["replan"]
    assert summary["count"] == len(times) and summary["accepted"] == len(accepted)
    assert summary["rate_hz"] == pytest.approx(50.0)
    assert rollout_summary(runs["vboc"])["replan"] is None
    assert ReplanningVBOC(plan, ReplanSettings(rate_hz=100.0)).replan_ticks[:3] == (5, 10, 15)   # 100 Hz at 500 Hz


def test_by_default_each_replan_starts_once_the_one_before_is_ready(plan: Plan) -> None:
    """The default rate (0): a replan starts once the one before it is done and charged (here a fixed 30 ms, a
    whole number of ticks: at the tick it is ready), none is dropped for the next being due, and all but one ready after liftoff take over."""
    assert ReplanSettings().as_fast_as_ready
    r = run_track(plan, TrackOptions(controller="vboc-replan", replan_clock="none", replan_latency_s=0.03))
    times = np.array([x["t_s"] for x in r.replans])
    T = float(plan.tracking.t_s[-1])
    assert times[0] == pytest.approx(0.002) and np.allclose(np.diff(times), 0.03)
    # The last one starts before the knot MIN_REPLAN_INTERVALS - 1 before liftoff, the next would not.
    from jumpcli.control.replan import MIN_REPLAN_INTERVALS

    stop_s = float(plan.reference.t_knots_s[-MIN_REPLAN_INTERVALS])
    assert times[-1] < stop_s <= times[-1] + 0.03 + 0.002 and stop_s < T
    assert not any("next replan is due" in x["message"] for x in r.replans)
    late = [x for x in r.replans if x["status"] == "dropped"]
    assert all("after the plan's liftoff" in x["message"] for x in late) and len(late) <= 1
    assert sum(x["status"] == "accepted" for x in r.replans) >= len(times) - 2


def test_the_planner_starts_each_replan_the_moment_it_is_free(plan: Plan) -> None:
    """As fast as ready, with a charge that is not a whole number of ticks (5 ms at 2 ms ticks): each replan starts
    when the one before is done, from the state of the last tick by then, and takes over at the first tick after it
    is ready: the planner is never idle, so the replans come at 1 / 5 ms, not every third tick."""
    r = run_track(plan, TrackOptions(controller="vboc-replan", replan_clock="none", replan_latency_s=0.005))
    dt = plan.tracking.ctrl_dt_s
    recs = [x for x in r.replans if x["status"] == "accepted"]
    assert len(recs) >= 10
    for before, after in zip(recs, recs[1:]):
        assert after["started_s"] == pytest.approx(before["ready_s"])
        assert after["t_s"] <= after["started_s"] < after["t_s"] + dt - 1e-9      # the last tick by then
        assert after["ready_s"] == pytest.approx(after["started_s"] + 0.005)
    used = [x for x in recs if x["used_from_s"] is not None]
    assert len(used) >= len(recs) - 1
    for x in used:
        assert x["ready_s"] - 1e-9 <= x["used_from_s"] < x["ready_s"] + dt - 1e-9    # the first tick after ready
    assert rollout_summary(r)["replan"]["rate_hz"] == pytest.approx(200.0, rel=0.05)


def test_a_replan_not_ready_in_time_is_dropped_and_the_takeoff_is_vbocs(runs: dict[str, Rollout], plan: Plan) -> None:
    """With 1 s of latency charged every replan is dropped (not ready when the next is due: abandoned, whatever
    its NLP did), none takes over, and the rollout is plain VBOC's tick for tick."""
    r = run_track(plan, TrackOptions(controller="vboc-replan", replan_rate_hz=50.0, replan_latency_s=1.0))
    assert r.replans and all(x["status"] == "dropped" and x["used_from_s"] is None for x in r.replans)
    assert all(x["charged_s"] >= 1.0 and "after the next replan is due" in x["message"] for x in r.replans)
    v = runs["vboc"]
    assert np.array_equal(r.qpos, v.qpos) and np.array_equal(r.forces_cmd_n, v.forces_cmd_n)


def test_a_replan_is_dropped_when_it_would_be_ready_after_the_liftoff(plan: Plan) -> None:
    """A replan ready before the next one is due but after the plan's liftoff time is dropped too."""
    c = ReplanningVBOC(plan, ReplanSettings(rate_hz=6.25, latency_s=0.1, clock="none"))    # at 0.16 s, ready 0.26 s
    c.reset()
    tr = plan.tracking
    for k in range(len(tr.t_s)):
        c.command(k * tr.ctrl_dt_s, TrackingState.from_plan(tr, k))
    assert [x.t_s for x in c.replans] == pytest.approx([0.16])
    assert c.replans[0].status == "dropped" and "after the plan's liftoff" in c.replans[0].message


def test_a_failed_replan_keeps_the_plan(plan: Plan) -> None:
    """A replan whose NLP does not converge (one iteration allowed) fails: recorded, and the controller goes on
    with the plan it had, commanding what VBOC commands."""
    c = ReplanningVBOC(plan, ReplanSettings(rate_hz=25.0, clock="none", max_iter=1))
    v = VBOCController(plan)
    c.reset()
    v.reset()
    tr = plan.tracking
    rng = np.random.default_rng(3)
    for k in range(len(tr.t_s)):
        st = TrackingState.from_plan(tr, k)
        st = TrackingState(com_pos_world_m=st.com_pos_world_m + 0.01 * rng.normal(size=3), R_world_body=st.R_world_body,
                           com_vel_world_mps=st.com_vel_world_mps, omega_body_radps=st.omega_body_radps,
                           foot_pos_world_m=st.foot_pos_world_m, foot_contact=st.foot_contact)
        t = k * tr.ctrl_dt_s
        assert np.array_equal(c.command(t, st).forces_world_n, v.command(t, st).forces_world_n)
    assert len(c.replans) == len(c.replan_ticks) >= 3 and all(x.status == "failed" and x.message for x in c.replans)
    assert all(x.landing_m is None and x.com_path_m is None for x in c.replans)
    assert c.active_plan is plan


def test_replanning_keeps_the_target_under_a_mass_mismatch(runs: dict[str, Rollout], plan: Plan) -> None:
    """The simulated robot 15 % heavier than planned: replanning from the measured state keeps predicting the
    target and lands within 2 cm of it, as VBOC on its one plan does (its terminal weight on the landing miss
    steers the liftoff; before it, VBOC landed 4.7 cm short and replanning 2.1 cm)."""
    vboc, replan = runs["vboc heavy"], runs["replan heavy"]
    assert replan.status == "ok" and replan.metrics.touchdown_com_m is not None
    err_vboc, err_replan = vboc.metrics.landing_error_horizontal_m, replan.metrics.landing_error_horizontal_m
    assert err_replan < 0.02 and err_vboc < 0.02, (err_replan, err_vboc)
    accepted = [x for x in replan.replans if x["status"] == "accepted"]
    target = plan.reference.target_com_world_m
    assert accepted and np.linalg.norm(np.subtract(accepted[-1]["landing_m"], target)[:2]) < 0.02


def test_the_rollout_file_round_trips_the_replans(runs: dict[str, Rollout], tmp_path: Path) -> None:
    """Saved and loaded, the replan record is the same; a record with an unknown status is refused naming it."""
    path = save_rollout(runs["replan"], tmp_path / "r.npz")
    back = load_rollout(path)
    assert back.replans == json.loads(json.dumps(runs["replan"].replans))
    assert load_rollout(save_rollout(runs["vboc"], tmp_path / "v.npz")).replans is None
    with np.load(path) as f:
        arrays = dict(f)
    header = json.loads(str(arrays["header"]))
    header["replans"][0]["status"] = "maybe"
    arrays["header"] = np.array(json.dumps(header))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(PlanFileError, match=r"header\.replans\[0\]\.status"):
        load_rollout(bad)


def test_replan_options_are_checked_and_reach_the_controller(plan: Plan) -> None:
    """The replan settings are validated (naming the option) and given to vboc-replan."""
    with pytest.raises(InputError, match="replan_clock"):
        TrackOptions(controller="vboc-replan", replan_clock="sundial")
    with pytest.raises(InputError, match="replan_rate_hz"):
        TrackOptions(controller="vboc-replan", replan_rate_hz=-1.0)
    c = make_controller("vboc-replan", plan, TrackOptions(controller="vboc-replan", replan_rate_hz=50.0))
    assert isinstance(c, ReplanningVBOC) and c.period_ticks == 10
    result = runner.invoke(app, ["track", "forward_jump", "-c", "vboc-replan", "--replan-clock", "sundial"])
    assert result.exit_code == 2 and "--replan-clock" in result.output


def test_batch_runs_vboc_and_vboc_replan_side_by_side(tmp_path: Path) -> None:
    """`batch --controllers vboc,vboc-replan`: a row per controller, the replanning one with its replan summary."""
    sweep = tmp_path / "s.yaml"
    sweep.write_text("name: s\nbase: forward_jump\ntrack: {replan: {rate_hz: 25, clock: none}}\n")
    out = tmp_path / "r.jsonl"
    result = runner.invoke(app, ["batch", str(sweep), "--controllers", "vboc,vboc-replan", "-o", str(out),
                                 "--workers", "1"])
    assert result.exit_code == 0, result.output
    rows = {r["controller"]: r for r in map(json.loads, out.read_text().splitlines())}
    assert set(rows) == {"vboc", "vboc-replan"} and all(r["success"] for r in rows.values())
    assert rows["vboc"]["replan"] is None
    # 25 Hz: every 40 ms from 0.04 s while four of the forward jump's 20 ms intervals are left (to 0.16 s).
    assert rows["vboc-replan"]["replan"]["count"] == 4 and rows["vboc-replan"]["replan"]["accepted"] > 0


def test_discretising_on_the_moving_rows_gives_the_full_exponentials(plan: Plan) -> None:
    """zoh_discretize on the states that move alone (a replan's) equals the full exponential's A_d, B_d, on the
    plan's own linearisation and on one scaled up 40 times (so that scaling and squaring is needed); a row
    claimed still that is not is refused."""
    from jumpcli.plan.riccati import zoh_discretize

    A, B = plan.tracking.A[:-1], plan.tracking.B[:-1]
    for scale in (1.0, 40.0):
        full = zoh_discretize(scale * A, scale * B, 0.002)
        rows = zoh_discretize(scale * A, scale * B, 0.002, moving_rows=12)
        for a, b in zip(full, rows):
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(a).max())
    with pytest.raises(ValueError, match="moving_rows"):
        zoh_discretize(A, B, 0.002, moving_rows=6)


def _tracking_of(plan: Plan, fine_s: float | None):
    """``plan``'s tracking matrices remade from its own solution on its knots, as a replan's are, with ``fine_s``."""
    from jumpcli.plan.planner import resample_and_riccati
    from jumpcli.plan.srb import rotation_matrices
    from jumpcli.plan.trajopt import TrajOptSolution
    from jumpcli.sim.measure import robot_params

    sol = TrajOptSolution(X=plan.X, forces_world_n=plan.forces_n, feet_world_m=plan.feet_m, status="", success=True,
                          iterations=0, solve_time_ms=0.0, build_time_ms=0.0, objective=0.0, solver="")
    return resample_and_riccati(plan.spec, plan.reference, sol, rotation_matrices(plan.reference.euler_seq, plan.X[:, 3:6]),
                                robot_params(plan.spec.robot), t_knots_s=np.asarray(plan.t_knots_s), fine_s=fine_s)


def test_a_replans_riccati_is_coarse_only_beyond_its_near_part(bundled_plans: dict[str, Plan]) -> None:
    """With ``fine_s`` the recursion is tick by tick over the near part only: a near part covering the horizon gives
    the same matrices to the bit; 40 ms of it gives, over the 20 ms a replan's plan is in use before the next takes
    over, QP matrices within 2 % of the tick-by-tick ones (G; H within 0.5 %), and positive definite H throughout
    (a far tick's: its coarse step's).
    Coarse steps start only after the last change of the stance (trot_gap's)."""
    plan = bundled_plans["forward_jump"]
    fine = _tracking_of(plan, None)
    assert all(np.array_equal(getattr(fine, f), getattr(_tracking_of(plan, 10.0), f)) for f in ("P", "qp_H", "qp_G"))
    coarse = _tracking_of(plan, 0.04)
    assert coarse.qp_H.shape == fine.qp_H.shape and coarse.qp_G.shape == fine.qp_G.shape
    assert not np.array_equal(coarse.qp_G, fine.qp_G)
    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float((np.abs(a - b).max(axis=(1, 2)) / np.abs(b).max(axis=(1, 2))).max())
    assert rel(coarse.qp_G[:10], fine.qp_G[:10]) < 0.02 and rel(coarse.qp_H[:10], fine.qp_H[:10]) < 0.005
    np.linalg.cholesky(coarse.qp_H)
    trot = bundled_plans["trot_gap"]
    contact = np.asarray(trot.tracking.contact)
    last_change_s = (np.flatnonzero(np.any(contact[1:] != contact[:-1], axis=1))[-1] + 1) * trot.tracking.ctrl_dt_s
    assert last_change_s > 0.04
    from_change = _tracking_of(trot, 0.0).qp_G
    assert np.array_equal(from_change, _tracking_of(trot, float(last_change_s)).qp_G)
    assert not np.array_equal(from_change, _tracking_of(trot, None).qp_G)      # coarse after it


def test_the_recording_draws_each_accepted_plan_at_its_time(runs: dict[str, Rollout], plan: Plan,
                                                            tmp_path: Path) -> None:
    """`report`'s recording of a replanning rollout: the plan of the moment at each accepted replan's time,
    its knots then its predicted touchdown, and all of them with their touchdowns as static entities."""
    import pyarrow as pa

    try:
        from rerun.chunk import RrdReader
    except ImportError:  # pragma: no cover - older rerun
        from rerun.experimental import RrdReader
    from jumpcli.report.recording import write_recording

    r = runs["replan heavy"]
    path = write_recording(tmp_path / "replan.rrd", plan, [r])
    static, temporal = {}, []
    for chunk in RrdReader(path).stream():
        entity = chunk.entity_path.lstrip("/")
        if entity == "world/vboc_replan/replan/path" and not chunk.is_static:
            temporal.append(chunk.to_record_batch())
        elif entity.startswith("world/vboc_replan/replan/") and chunk.is_static:
            static[entity] = chunk.to_record_batch()
    accepted = [x for x in r.replans if x["status"] == "accepted"]
    times = np.sort(np.concatenate([b.column("sim_time").cast(pa.int64()).to_numpy() for b in temporal])) * 1e-9
    assert np.allclose(times, [x["t_s"] for x in accepted], atol=1e-9)
    strips = [s for b in temporal for s in b.column("LineStrips3D:strips").to_pylist()]
    last = max(zip(times, strips), key=lambda ts: ts[0])[1][0]
    assert np.allclose(last, np.vstack([accepted[-1]["com_path_m"], accepted[-1]["landing_m"]]))
    assert {"world/vboc_replan/replan/paths", "world/vboc_replan/replan/touchdowns"} <= set(static)


@pytest.mark.parametrize("bad", [{"rate_hz": -1.0}, {"latency_s": -0.01}, {"latency_s": math.inf},
                                 {"clock": "sundial"}, {"max_iter": 0}, {"max_iter": True}])
def test_replan_settings_refuse_a_bad_value_naming_it(bad: dict) -> None:
    """Every setting is checked when the settings are made (each error names its field)."""
    with pytest.raises(ValueError, match=next(iter(bad))):
        ReplanSettings(**bad)


def test_no_replan_over_the_last_interval(runs: dict[str, Rollout], plan: Plan) -> None:
    """Replans stop once fewer than MIN_REPLAN_INTERVALS intervals are left (the last one's NLP planned
    touchdowns 11-13 cm short): the knot MIN_REPLAN_INTERVALS before liftoff is the last one replanned from."""
    from jumpcli.control.replan import MIN_REPLAN_INTERVALS

    records = runs["replan"].replans
    assert MIN_REPLAN_INTERVALS >= 2
    assert records and min(x["intervals"] for x in records) == MIN_REPLAN_INTERVALS
    grid = plan.reference.t_knots_s
    assert max(x["t_s"] for x in records) == pytest.approx(grid[-1 - MIN_REPLAN_INTERVALS])


def test_a_replan_plans_for_the_target(bundled_plans: dict[str, Plan]) -> None:
    """A replan weighs the landing miss REPLAN_LANDING_WEIGHT_SCALE times the motion's: from a state on the plan,
    the pronk jump's first replan predicts its touchdown within 2 mm of the target and nearer than the plan made
    before the jump (the motion's weight; its reference lifts off within the legs' reach), 3.6 mm off."""
    plan = bundled_plans["pronk_jump"]
    c = ReplanningVBOC(plan, ReplanSettings(rate_hz=50.0, clock="none"))
    c.reset()
    tr = plan.tracking
    k = 0
    while not c.replans:
        c.command(k * tr.ctrl_dt_s, TrackingState.from_plan(tr, k))
        k += 1
    target = plan.reference.target_com_world_m[:2]
    miss = lambda p: float(np.linalg.norm(np.asarray(p)[:2] - target))  # noqa: E731
    assert c.replans[0].status == "accepted"
    assert miss(c.replans[0].landing_m) < min(0.002, miss(plan.prediction.touchdown_com_pos_m))


def test_a_takeoff_ending_on_two_feet_replans_at_the_motions_landing_weight(bundled_plans: dict[str, Plan]) -> None:
    """The landing weight is scaled only where the takeoff ends on all four feet (as VBOC's landing term)."""
    from jumpcli.control.replan import REPLAN_LANDING_WEIGHT_SCALE, replan_spec

    for name, plan in bundled_plans.items():
        spec = plan.spec
        scale = REPLAN_LANDING_WEIGHT_SCALE if spec.contacts[-1].all() else 1.0
        assert replan_spec(spec).weights == dataclasses.replace(spec.weights,
                                                                landing_pos=spec.weights.landing_pos * scale), name
    assert not bundled_plans["trot_gap"].spec.contacts[-1].all()
