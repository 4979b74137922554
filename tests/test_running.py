"""Running jumps (jumpcli.run.running): run-up gait, jump trigger planning from the measured state, handover.

The expensive runs (a full sequence costs a few seconds of wall time: about 3 s of run-up,
the jump and 1 s of gait) are made once per module and shared. Every run charges its
planning a fixed latency (``fixed_planning``, tests/conftest.py), never the CPU time it took:
outcomes do not depend on the machine's load, and no test asserts on time. Landing errors
are printed; run with ``-s`` to see them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.plan import so3
from jumpcli.cli import app
from jumpcli.errors import InputError
from jumpcli.plan.motion import bundled_motions, load_motion, motion_from_text
from jumpcli.plan.planner import plan_motion
from jumpcli.plan.choices import resolve
from jumpcli.plan.reference import StartState, build_reference
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import mini_cheetah, robot_params
from jumpcli.run.rollout import PHASE_GAIT, PHASE_RUNUP, PHASE_TAKEOFF, load_rollout, save_rollout
from jumpcli.run.running import (
    JUMP_LATE,
    JUMP_ON_TIME,
    JUMP_REFUSED,
    RunOptions,
    RunResult,
    check_running,
    predict_cycle_start,
    run_running,
)
from jumpcli.run.track import TrackOptions
from jumpcli.plan.trajopt import solve_takeoff

runner = CliRunner()
RUNNING = ("pronk_jump", "bound_platform", "trot_gap", "trot_hurdle")
# A lateral shove during the run-up, a cycle before the trigger of trot_gap: 40 N for 0.1 s.
PUSH = RunOptions(runup_push_force_n=40.0, runup_push_direction=(0.0, 1.0, 0.0), runup_push_start_s=2.45,
                  runup_push_duration_s=0.1)


def _spec(name: str):
    return load_motion(bundled_motions()[name])


@pytest.fixture(scope="module")
def full_runs(trot_gap_runs: dict[str, RunResult], fixed_planning: RunOptions) -> dict[tuple[str, str], RunResult]:
    """trot_gap (the session's, tests/conftest.py) and bound_platform, the whole sequence, with VBOC and open loop."""
    runs = {("trot_gap", c): r for c, r in trot_gap_runs.items()}
    runs.update({("bound_platform", c): run_running(_spec("bound_platform"), TrackOptions(controller=c),
                                                    run=fixed_planning)
                 for c in ("vboc", "open-loop")})
    return runs


@pytest.fixture(scope="module")
def pushed(fixed_planning: RunOptions) -> RunResult:
    """trot_gap's run-up with a lateral push before the trigger, up to the handover."""
    push = dataclasses.replace(PUSH, charge_clock=fixed_planning.charge_clock,
                               plan_latency_s=fixed_planning.plan_latency_s)
    return run_running(_spec("trot_gap"), run=push, until="handover")


# --------------------------------------------------------------------------- the motion files


def test_bundled_running_motions_state_gait_speed_and_obstacle() -> None:
    """The four running motions are running jumps: a gait, a speed the gait reaches, an obstacle ahead."""
    for name in RUNNING:
        spec = _spec(name)
        assert spec.is_running and spec.gait in ("pronk", "bound", "trot"), name
        assert 0.0 < spec.initial.speed_mps <= mini_cheetah().top_speed_mps
        ob = spec.obstacle
        assert ob.distance_m > 2.0
        # The terrain has the obstacle where the file says.
        x = ob.near_edge_m + 0.5 * ob.width_m
        z = spec.terrain.height_m(x, 0.0)
        expected = {"gap": -math.inf, "hurdle": ob.height_m, "platform": ob.height_m, "none": 0.0}[ob.kind]
        assert z == expected, name
        assert spec.terrain.height_m(ob.near_edge_m - 0.05, 0.0) == 0.0
        check_running(spec)   # runs up to speed and plans before the obstacle
    assert _spec("trot_gap").obstacle.width_m == pytest.approx(0.25)
    assert _spec("bound_platform").obstacle.height_m == pytest.approx(0.16)
    assert _spec("trot_hurdle").obstacle.height_m == pytest.approx(0.14)


def test_nominal_running_plan_lands_past_the_obstacle() -> None:
    """`jumpcli plan` of a running motion: the nominal takeoff lands where the obstacle says."""
    spec = _spec("trot_gap")
    plan = plan_motion(spec)
    ob = spec.obstacle
    assert plan.target_landing_m[0] == pytest.approx(ob.far_edge_m + ob.land_past_m)
    assert plan.reference.x0[0] == pytest.approx(plan.target_landing_m[0] - spec.landing.target_xy_m[0])
    # Every stance foothold is short of the gap.
    assert plan.feet_m[plan.reference.contacts][:, 0].max() < ob.near_edge_m


BAD_RUNNING = [
    ("speed beyond the gait", "initial: {speed: 1.5}", r"initial\.speed: the trot of mini_cheetah runs at more than 0 and at most 1\.3 m/s"),
    ("no speed", "initial: {speed: 0.0}", r"initial\.speed"),
    ("unknown gait", "gait: gallop", r"gait: unknown gait 'gallop'"),
    ("stand gait", "gait: stand", r"gait: a running jump needs a running gait"),
    ("unknown obstacle", "obstacle: {kind: wall, distance: 2.8}", r"obstacle\.kind: unknown obstacle 'wall'"),
    ("gap without width", "obstacle: {kind: gap, distance: 2.8}", r"obstacle\.width: missing"),
    ("hurdle without height", "obstacle: {kind: hurdle, distance: 2.8}", r"obstacle\.height: missing"),
    ("run from a stand", "obstacle: null\ngait: stand\nrun: {ramp: 1.0}", r"run: only a running jump"),
    ("open ground with terrain", "obstacle: null\nterrain: {gaps: [{x: [0.5, 0.7]}]}",
     r"terrain: a trot at 1 m/s with no obstacle section is a running jump over open ground"),
    ("open ground without a length", "obstacle: null\nlanding: {target: [0.0, 0.2]}",
     r"landing\.target: a trot at 1 m/s with no obstacle section is a running jump over open ground; it needs its length"),
]


def _trot_gap_text(change: str) -> str:
    base = {"name": "name: tg", "gait": "gait: trot", "takeoff": "takeoff: {knots: 17, dt: 0.025}",
            "initial": "initial: {speed: 1.0}",
            "obstacle": "obstacle: {kind: gap, distance: 2.8, width: 0.25, land_past: 0.30}",
            "landing": "landing: {target: [1.3, 0.0]}"}
    for line in change.splitlines():
        key = line.split(":")[0]
        base[key] = line
    return "\n".join(v for v in base.values() if not v.endswith(": null")) + "\n"


@pytest.mark.parametrize("change,pattern", [b[1:] for b in BAD_RUNNING], ids=[b[0] for b in BAD_RUNNING])
def test_bad_running_motion_is_one_input_error(change: str, pattern: str) -> None:
    """Each bad running motion: one InputError line naming the field."""
    with pytest.raises(InputError, match=pattern) as exc:
        spec = motion_from_text(_trot_gap_text(change), "m.yaml")
        check_running(spec)
    assert "\n" not in str(exc.value)


def test_a_running_gait_at_a_speed_without_obstacle_runs_up_on_open_ground() -> None:
    """No obstacle section, a running gait and a speed: a running jump over open ground (the simulator
    cannot start a static jump moving). Its mark is at the touchdown of the first takeoff the run-up
    allows, and bounds nothing; another run-up speed moves it with the run-up."""
    spec = motion_from_text(_trot_gap_text("obstacle: null\nlanding: {target: [0.4, 0.0]}"), "m.yaml")
    assert spec.is_running and spec.obstacle.open_ground and spec.obstacle.kind == "none"
    robot = mini_cheetah()
    P = robot.gait_period_s
    earliest = 1.0 * spec.run.ramp_s / 2.0 + 1.0 * (spec.run.steady_cycles * P + P + P)
    assert spec.nominal_start_xy_m[0] == pytest.approx(math.ceil(earliest * 100.0 - 1e-6) / 100.0)
    assert spec.landing_xy_world_m[0] == pytest.approx(spec.nominal_start_xy_m[0] + 0.4)
    assert spec.terrain.boxes == () and spec.terrain.gaps == ()
    # A 0.4 m jump, which a mark on flat ground refuses for its feet, fits: nothing is ahead of them.
    geo = check_running(spec, robot)
    assert geo.nominal_start_x_m == pytest.approx(geo.earliest_start_x_m, abs=0.01)
    marked = motion_from_text(_trot_gap_text(f"obstacle: {{kind: none, distance: {spec.obstacle.distance_m}}}\n"
                                             f"landing: {{target: [0.4, 0.0]}}"), "m.yaml")
    with pytest.raises(InputError, match=r"too close to the obstacle for its feet"):
        check_running(marked, robot)
    fast = check_running(spec, robot, RunOptions(speed_mps=robot.top_speed_mps))
    assert fast.nominal_start_x_m == pytest.approx(fast.earliest_start_x_m, abs=0.01)
    assert fast.landing_x_m > geo.landing_x_m
    # A stand, or a running gait at no speed or with a contact table, is still a static jump.
    for change in ("gait: stand", "initial: {speed: 0.0}"):
        assert not motion_from_text(_trot_gap_text("obstacle: null\n" + change), "m.yaml").is_running


def test_a_platform_without_width_holds_the_landing_and_the_gait_after_it() -> None:
    """The default platform: land_past, the robot's front and twice its top speed over the gait after touchdown
    (a Go1 bound at 1.23 m/s ran off the far end of the old 1.6 m default 0.72 s after touchdown)."""
    for robot_name in ("mini_cheetah", "go1"):
        for after in (None, 3.0):
            run = "" if after is None else f"\nrun: {{after_landing: {after}}}"
            spec = motion_from_text(_trot_gap_text(f"robot: {robot_name}\nobstacle: {{kind: platform, distance: 2.8, "
                                                   f"height: 0.1}}{run}"), "m.yaml")
            robot = robot_params(spec.robot)
            travel = 2.0 * robot.top_speed_mps * max(after or 1.0, 1.0)
            width = spec.obstacle.width_m
            assert 0.3 + robot.front_extent_m + travel <= width < 0.3 + robot.front_extent_m + travel + 0.1
    given = motion_from_text(_trot_gap_text("obstacle: {kind: platform, distance: 2.8, height: 0.1, width: 1.2}"),
                             "m.yaml")
    assert given.obstacle.width_m == pytest.approx(1.2)


def test_obstacle_too_close_is_refused_before_simulating() -> None:
    """An obstacle nearer than the run-up to speed plus a planned takeoff: InputError naming the distance."""
    spec = motion_from_text(_trot_gap_text("obstacle: {kind: gap, distance: 1.2, width: 0.25}"), "m.yaml")
    with pytest.raises(InputError, match=r"obstacle\.distance: 1\.2 m is too close .* at least \d\.\d\d m ahead"):
        check_running(spec)
    # The suggested distance is enough.
    msg = ""
    try:
        check_running(spec)
    except InputError as exc:
        msg = str(exc)
    need = float(msg.split("at least ")[1].split(" m")[0])
    ok = motion_from_text(_trot_gap_text(f"obstacle: {{kind: gap, distance: {need + 0.01}, width: 0.25}}"))
    check_running(ok)
    # A speed override beyond the robot's top speed names the flag.
    with pytest.raises(InputError, match=r"--speed: the trot of mini_cheetah runs .* at most 1\.3 m/s"):
        check_running(ok, run=RunOptions(speed_mps=1.4))
    with pytest.raises(InputError, match=r"run option speed"):
        RunOptions(speed_mps=-1.0)


def test_the_front_kept_off_a_hurdle_before_liftoff_is_not_the_feet() -> None:
    """The robot's front that a takeoff keeps short of a hurdle is its trunk's and legs' (the front thighs), not the
    front feet's, which stand ahead of the hips and keep short of the edge by their own footholds: a Go1 trot over
    a 5 cm hurdle drawn as a user writes it (generalisation seed 2027, g030: 1.34 m to 0.45 m past it) was refused as
    starting 1.7 cm too close, and lands when run (3.4 %)."""
    text = ("name: g030_run_hurdle\nrobot: go1\ngait: trot\ninitial: {speed: 1.04}\n"
            "obstacle: {kind: hurdle, distance: 3.2, height: 0.05}\nlanding: {target: [1.34, 0.0]}\n")
    spec = motion_from_text(text, "m.yaml")
    robot = robot_params(spec.robot)
    assert robot.front_extent_m < float(np.max(robot.foot_pos_stand_body_m[:, 0])) + robot.foot_radius_m   # not a foot
    check_running(spec)


def _pronk_hurdle(dx: float, distance: float = 2.8) -> str:
    """pronk_jump's file over a 12 cm hurdle instead of a mark, with the jump length and obstacle distance given."""
    text = bundled_motions()["pronk_jump"].read_text()
    text = text.replace("obstacle: {kind: none, distance: 2.8, land_past: 0.30}",
                        f"obstacle: {{kind: hurdle, distance: {distance}, width: 0.04, height: 0.12, land_past: 0.30}}")
    return text.replace("landing: {target: [1.0, 0.0]}", f"landing: {{target: [{dx}, 0.0]}}")


def _refusal(text: str) -> str:
    with pytest.raises(InputError) as exc:
        check_running(motion_from_text(text, "m.yaml"))
    return str(exc.value)


def test_the_geometry_refusal_advice_works_the_first_time() -> None:
    """A pronk over a hurdle too close for a 0.9 m jump, a 1.2 m one whose run-up is too short, and an
    obstacle no length fits: each refusal's advice, followed as written, is accepted (and the window it
    gives is tight to the centimetre)."""
    msg = _refusal(_pronk_hurdle(0.9))
    lo, hi = (float(v) for v in re.search(r"a jump of (\d\.\d\d) to (\d\.\d\d) m fits", msg).groups())
    for dx in (lo, hi):
        check_running(motion_from_text(_pronk_hurdle(dx)))
    for dx in (lo - 0.01, hi + 0.01):
        _refusal(_pronk_hurdle(round(dx, 2)))
    msg = _refusal(_pronk_hurdle(1.2))
    assert msg.startswith("m.yaml: obstacle.distance: 2.8 m is too close")
    need = float(re.search(r"at least (\d\.\d\d) m ahead", msg).group(1))
    check_running(motion_from_text(_pronk_hurdle(1.2, need)))
    assert f"a jump of {lo:.2f} to {hi:.2f} m fits" in msg          # or a length that fits
    msg = _refusal(_pronk_hurdle(0.9, 2.2))
    dx, need = (float(v) for v in re.search(
        r"lengthen the jump to landing.target \[(\d\.\d\d), 0\] and put the obstacle at least (\d\.\d\d) m", msg).groups())
    check_running(motion_from_text(_pronk_hurdle(dx, need)))


def test_plan_refuses_what_track_refuses(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`jumpcli plan` checks a running jump's geometry as `track` does: the same line, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.yaml").write_text(_pronk_hurdle(0.9))
    lines = []
    for command in ("plan", "track"):
        result = runner.invoke(app, [command, "m.yaml"])
        assert result.exit_code == 2, result.output
        lines.append(result.stderr.strip())
    assert lines[0] == lines[1] and "too close to the obstacle" in lines[0] and "\n" not in lines[0]
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("change,pattern", [
    ("initial: {speed: 1.6}", r"initial\.speed"),
    ("obstacle: {kind: gap, distance: 1.0, width: 0.25}", r"obstacle\.distance: 1 m is too close"),
    ("gait: gallop", r"gait: unknown gait"),
], ids=["speed", "too close", "gait"])
def test_cli_track_bad_running_input_exit_2_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                           change: str, pattern: str) -> None:
    """`jumpcli track` on a bad running motion: one line, exit code 2, no runs/ folder (nothing simulated)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.yaml").write_text(_trot_gap_text(change))
    result = runner.invoke(app, ["track", "m.yaml"])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert __import__("re").search(pattern, lines[0]), lines[0]
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("motion,flags,pattern", [
    ("trot_gap", ["--speed", "1.6"], r"^error: --speed: the trot of mini_cheetah runs at more than 0 and at most 1\.3 m/s"),
    ("trot_gap", ["--plan-latency", "-0.1"], r"^error: --plan-latency: expected a finite number >= 0"),
    ("trot_gap", ["--charge-clock", "sundial"], r"^error: --charge-clock: expected one of cpu, wall, none"),
    ("backflip", ["--speed", "1.0"], r"^error: --speed: only for running jumps .* backflip is a static jump"),
], ids=["speed", "latency", "clock", "static"])
def test_cli_track_bad_run_flags_exit_2_write_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, motion: str,
                                                      flags: list[str], pattern: str) -> None:
    """The run-up flags of `jumpcli track`: a bad value, or any on a static jump, is one line naming the flag."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", motion, *flags])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and __import__("re").search(pattern, lines[0]), result.stderr
    assert not (tmp_path / "runs").exists()


def test_cli_track_speed_flag_sets_the_run_up(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`--speed 0.7` runs trot_gap's run-up at 0.7 m/s (the file says 1.0) and the rollout records it."""
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["track", "trot_gap", "--speed", "0.7", "--charge-clock", "none", "--json"])
    assert result.exit_code == 0, result.output
    rollout = load_rollout(Path(json.loads(result.stdout)["rollout_path"]))
    assert rollout.run["speed_mps"] == pytest.approx(0.7)
    assert rollout.run["options"]["speed_mps"] == pytest.approx(0.7)
    assert rollout.run["charge_clock"] == "none"
    runup = (rollout.phase == PHASE_RUNUP) & (rollout.t_s > rollout.t_s[rollout.phase == PHASE_RUNUP][0] + 1.5)
    assert float(np.mean(rollout.com_vel_mps[runup, 0])) == pytest.approx(0.7, rel=0.1)


# --------------------------------------------------------------------------- prediction and trigger


def test_prediction_is_the_periodic_gait() -> None:
    """On a synthetic periodic record the predictor returns the same phase one period later, moved on."""
    dt, P = 0.002, 0.25
    n = 400
    t = np.arange(n) * dt
    pos = np.column_stack([1.1 * t, 0.01 * np.sin(2 * np.pi * t / P), 0.29 + 0.01 * np.cos(2 * np.pi * t / P)])
    vel = np.column_stack([np.full(n, 1.1), 0.01 * 2 * np.pi / P * np.cos(2 * np.pi * t / P), np.zeros(n)])
    R = np.array([so3.exp([0.0, 0.02 * np.sin(2 * np.pi * tt / P), 0.0]) for tt in t])
    w = np.zeros((n, 3))
    feet = np.repeat(pos[:, None, :], 4, axis=1) + [0.2, 0.1, -0.29]
    contact = np.ones((n, 4), dtype=bool)
    now = 300
    t_c = t[now] + 0.1
    s = predict_cycle_start(t, pos, vel, R, w, feet, contact, now, t_c, P, np.ones(4, dtype=bool))
    k = now + int(round(0.1 / dt)) - int(round(P / dt))
    np.testing.assert_allclose(s.com_pos_m, pos[k] + [1.1 * P, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(s.com_vel_mps, vel[k])
    # The exact continuation of the signal at t_c.
    np.testing.assert_allclose(s.com_pos_m, [1.1 * t_c, 0.01 * np.sin(2 * np.pi * t_c / P),
                                            0.29 + 0.01 * np.cos(2 * np.pi * t_c / P)], atol=1e-9)


def test_trigger_plans_from_the_measured_state(full_runs: dict, pushed: RunResult) -> None:
    """The plan starts from the state predicted from the recorded run-up, and a push changes it."""
    nominal = full_runs[("trot_gap", "vboc")]
    for r in (nominal, pushed):
        assert r.jump == JUMP_ON_TIME and r.plan is not None
        ro = r.rollout
        # The trigger's prediction, recomputed from the rollout's own record of the run-up.
        att = r.attempts[-1]
        now = int(np.flatnonzero(np.isclose(ro.t_s, att.trigger_s))[0])
        s = predict_cycle_start(ro.t_s, ro.com_pos_m, ro.com_vel_mps, ro.R_world_body, ro.omega_body_radps,
                                ro.feet_m, ro.foot_contact, now, att.cycle_start_s, 0.25,
                                r.plan.spec.contacts[0], r.plan.spec.terrain.height_m)
        np.testing.assert_allclose(r.plan.reference.x0[0:3], s.com_pos_m)
        np.testing.assert_allclose(r.plan.reference.x0[6:9], s.com_vel_mps)
        # (The angular velocity planned from is the whole robot's, not the trunk's the rollout records.)
        np.testing.assert_allclose(r.plan.reference.x0[9:12], att.start.omega_body_radps)
        np.testing.assert_allclose(att.start.R_world_body, s.R_world_body)
        stance = r.plan.spec.contacts[0]
        np.testing.assert_allclose(r.plan.reference.feet0_world_m[stance, :2], s.feet_m[stance, :2])
        # Handed over at the cycle start, planned before it, the prediction close to what happened.
        assert ro.run["takeoff_start_time_s"] == pytest.approx(att.cycle_start_s)
        assert ro.t_s[ro.takeoff_start - 1] == pytest.approx(att.cycle_start_s - ro.ctrl_dt_s)
        assert att.ready_s <= att.cycle_start_s
        err = np.linalg.norm(r.actual.com_pos_m - r.predicted.com_pos_m)
        assert err < 0.06
    a, b = nominal.plan, pushed.plan
    # The push moved the robot sideways: the plan starts there and steers back to the target.
    assert abs(b.reference.x0[1] - a.reference.x0[1]) > 0.02
    assert abs(b.prediction.liftoff_com_vel_mps[1] - a.prediction.liftoff_com_vel_mps[1]) > 0.05
    assert b.target_landing_m == pytest.approx(a.target_landing_m)
    assert not np.allclose(a.forces_n, b.forces_n, atol=1.0)


def test_late_and_refused_jumps(tmp_path) -> None:
    """Planning slower than the lead: the jump starts a cycle late; slower than a cycle: it is refused.

    The planner's delay is made reproducible (``charge_clock="none"``: only ``plan_latency`` is
    charged): 0.15 s against a lead of 0.1 s is late, and the next cycle, planned at once, is
    ready 0.2 s before it starts; 0.3 s is longer than a cycle (0.25 s): every plan is late
    until the takeoff would start too close to the gap.
    """
    spec = _spec("trot_gap")
    lead = dataclasses.replace(spec, run=dataclasses.replace(spec.run, plan_lead_s=0.1))
    late = run_running(lead, run=RunOptions(plan_latency_s=0.15, charge_clock="none"), until="handover")
    assert late.jump == JUMP_LATE
    assert [a.outcome for a in late.attempts] == [JUMP_LATE, JUMP_ON_TIME]
    first, used = late.attempts
    assert used.cycle_start_s == pytest.approx(first.cycle_start_s + 0.25)
    assert first.ready_s == pytest.approx(first.trigger_s + 0.15) and first.ready_s > first.cycle_start_s
    assert used.trigger_s == pytest.approx(first.ready_s, abs=0.0021) and used.ready_s <= used.cycle_start_s
    assert late.rollout.run["jump"] == JUMP_LATE
    assert late.rollout.run["takeoff_start_time_s"] == pytest.approx(used.cycle_start_s)
    refused = run_running(spec, run=RunOptions(plan_latency_s=0.3, charge_clock="none"), until="handover")
    assert refused.jump == JUMP_REFUSED and refused.plan is None
    assert refused.attempts and all(a.outcome == JUMP_LATE for a in refused.attempts)
    assert refused.rollout.run["jump"] == JUMP_REFUSED and "refused" in refused.rollout.status_message
    # The run ends there, short of the gap, and is no success.
    assert refused.rollout.com_pos_m[:, 0].max() < spec.obstacle.near_edge_m
    assert not refused.rollout.metrics.success
    # Its rollout file, which never reached a takeoff, reads back (takeoff_start: past the last tick).
    from jumpcli.run.rollout import load_rollout, save_rollout

    back = load_rollout(save_rollout(refused.rollout, tmp_path / "track-vboc.npz"))
    assert back.takeoff_start == back.n_ticks == refused.rollout.n_ticks
    assert back.metrics.failures == refused.rollout.metrics.failures


def test_last_cycle_before_the_hurdle_stretches_the_jump(fixed_planning: RunOptions) -> None:
    """trot_hurdle at 1.0 m/s: the window of takeoff starts from which the reach lands on the target and
    the trunk still clears the hurdle is shorter than a stride; the last cycle before the hurdle is
    planned with a jump longer than the reach (by less than a stride), and VBOC clears the hurdle."""
    spec = _spec("trot_hurdle")
    run = dataclasses.replace(fixed_planning, speed_mps=1.0)
    geo = check_running(spec, run=run)
    r = run_running(spec, TrackOptions(controller="vboc"), run=run)
    assert r.jump == JUMP_ON_TIME and len(r.attempts) == 1
    x_c = float(r.predicted.com_pos_m[0])
    stride = 1.0 * geo.period_s
    reach = geo.landing_x_m - geo.nominal_start_x_m - (spec.initial.speed_mps - 1.0) * (
        spec.takeoff.duration_s + geo.flight_time_s)
    assert geo.latest_start_x_m - (geo.landing_x_m - reach) < stride
    assert reach < geo.landing_x_m - x_c < reach + stride
    assert x_c + 0.9 * stride > geo.latest_start_x_m >= x_c
    m = r.rollout.metrics
    assert m.success, m.failures


def test_jump_out_of_reach_is_refused_with_the_reach() -> None:
    """At 0.5 m/s the trot jump reaches about 1 m, the hurdle needs more than 1.2 m: refused, and the
    run's notes say by how much."""
    import re

    r = run_running(_spec("trot_hurdle"), run=RunOptions(speed_mps=0.5), until="handover")
    assert r.jump == JUMP_REFUSED and not r.attempts
    assert "no earlier cycle was in reach: from 0.5" in r.rollout.status_message
    found = re.search(r"jump reaches (\d\.\d+) m, the last cycle before it needed (\d\.\d+) m", r.rollout.status_message)
    assert found and 0.8 < float(found[1]) < 1.2 and float(found[2]) > float(found[1]) + 0.1


# --------------------------------------------------------------------------- planning time


def test_planning_from_states_around_the_measured_one_converges(full_runs: dict, robot: RobotParams) -> None:
    """17 knots from states scattered around the measured takeoff state: every NLP converges and the plan
    starts where it was asked to. (How long it takes is measured by `jumpcli bench --suite running`.)"""
    spec = _spec("trot_gap")
    base = full_runs[("trot_gap", "vboc")].predicted
    rng = np.random.default_rng(0)
    spec = resolve(spec, robot, base)[0]
    for _ in range(8):
        start = StartState(com_pos_m=base.com_pos_m + rng.normal(size=3) * [0.01, 0.01, 0.003],
                           R_world_body=base.R_world_body @ so3.exp(rng.normal(size=3) * 0.01),
                           com_vel_mps=base.com_vel_mps + rng.normal(size=3) * 0.03,
                           omega_body_radps=base.omega_body_radps + rng.normal(size=3) * 0.1, feet_m=base.feet_m)
        sol = solve_takeoff(spec, build_reference(spec, robot, start), robot)
        assert sol.success, sol.status
        plan = plan_motion(spec, robot, start=start)
        np.testing.assert_allclose(plan.reference.x0[0:3], start.com_pos_m)
        np.testing.assert_allclose(plan.reference.x0[6:9], start.com_vel_mps)


# --------------------------------------------------------------------------- the whole sequence


def test_trot_jump_clears_the_gap_with_vboc(full_runs: dict) -> None:
    r = full_runs[("trot_gap", "vboc")]
    m = r.rollout.metrics
    assert m.success, m.failures
    ob = r.plan.spec.obstacle
    # Touched down beyond the gap, and no foot fell into it (none below the ground's level over the gap).
    td = r.rollout.metrics.touchdown_com_m
    assert td[0] > ob.far_edge_m
    feet = r.rollout.feet_m[r.rollout.takeoff_start:]
    over_gap = (feet[..., 0] > ob.near_edge_m) & (feet[..., 0] < ob.far_edge_m)
    assert over_gap.any() and feet[..., 2][over_gap].min() > -0.05
    # Success needs it: the landing surface starts at the gap's far edge, and nothing struck the gap's walls.
    assert r.rollout.landing_region["lo_m"][0] == pytest.approx(ob.far_edge_m)
    assert m.landing_surface_miss_m == 0.0 and m.obstacle_strikes == ()


def test_a_trot_on_open_ground_jumps_on_time_and_lands(fixed_planning: RunOptions) -> None:
    """The README's minimal running jump: a trot at 1 m/s and a 0.8 m jump, no obstacle section."""
    spec = motion_from_text("name: og\ngait: trot\ninitial: {speed: 1.0}\nlanding: {target: [0.8, 0.0]}\n", "og.yaml")
    r = run_running(spec, TrackOptions(controller="vboc"), run=fixed_planning)
    m = r.rollout.metrics
    print(f"open-ground trot: {m.landing_error_pct:.2f} % of {m.jump_distance_m:.3f} m")
    assert r.jump == JUMP_ON_TIME
    assert m.success, m.failures
    assert m.landing_error_pct < 5.0


def test_bound_jump_lands_on_the_platform_with_vboc(full_runs: dict) -> None:
    r = full_runs[("bound_platform", "vboc")]
    m = r.rollout.metrics
    assert m.success, m.failures
    ob = r.plan.spec.obstacle
    ro = r.rollout
    settled = ro.takeoff_start + int(round((m.touchdown_time_s + 1.0) / ro.ctrl_dt_s))
    # 1 s after touchdown it is on the platform, its feet on top.
    assert ro.com_pos_m[settled, 0] > ob.near_edge_m + 0.2
    down = ro.foot_contact[settled]
    assert np.all(np.abs(ro.feet_m[settled, down, 2] - ob.height_m) < 0.03)
    # The landing surface is the platform's top: from its near edge to its far edge.
    assert ro.landing_region["lo_m"][0] == pytest.approx(ob.near_edge_m)
    assert ro.landing_region["hi_m"][0] == pytest.approx(ob.far_edge_m)
    assert m.landing_surface_miss_m == 0.0


def test_running_rollout_records_the_whole_sequence(full_runs: dict, tmp_path: Path) -> None:
    """Stand, run-up, takeoff, flight, landing, gait in the phases; the trigger and timing in the file."""
    r = full_runs[("trot_gap", "vboc")]
    ro = r.rollout
    phases = list(dict.fromkeys(ro.phase.tolist()))
    assert phases[:3] == [0, PHASE_RUNUP, PHASE_TAKEOFF]
    assert PHASE_GAIT in phases
    run = ro.run
    for key in ("gait", "speed_mps", "jump", "trigger_time_s", "trigger_distance_m", "takeoff_start_time_s",
                "planning_ms", "nlp_ms", "attempts", "prediction_error"):
        assert key in run, key
    assert run["jump"] == JUMP_ON_TIME
    # The gait ran on after the landing for about run.after_landing.
    gait = np.flatnonzero(ro.phase == PHASE_GAIT)
    assert gait.size * ro.ctrl_dt_s > 0.8
    # Every tick's clipping at the motor limits is recorded, the gait's too: it commands, the loop clips (as for
    # every phase), so the commanded torques are the gait's own and the saturation counts see its ticks.
    clipped = np.count_nonzero(ro.tau_cmd_nm != ro.tau_applied_nm, axis=1)
    assert np.array_equal(ro.saturated_joints, clipped)
    assert ro.saturated_joints[np.isin(ro.phase, [PHASE_RUNUP, PHASE_GAIT])].any()
    path = save_rollout(ro, tmp_path / "track-vboc.npz")
    back = load_rollout(path)
    assert back.run == json.loads(json.dumps(run))
    assert back.metrics.success == ro.metrics.success


def test_open_loop_runs_the_same_jumps(full_runs: dict, capsys: pytest.CaptureFixture) -> None:
    """Open loop on the same runs (measured, printed; only that it ran is asserted)."""
    rows = []
    for (name, c), r in sorted(full_runs.items()):
        m = r.rollout.metrics
        assert r.rollout.status == "ok" and r.jump == JUMP_ON_TIME
        rows.append((name, c, m.success, None if m.landing_error_pct is None else round(m.landing_error_pct, 1),
                     None if m.landing_error_horizontal_m is None else round(m.landing_error_horizontal_m, 3)))
    with capsys.disabled():
        print("\nrunning jumps (motion, controller, success, landing error %, m):", rows)
