"""Defaults by rule (jumpcli.plan.choices): what a motion file leaves out is chosen so the motion can succeed,
explicit keys win, and every choice is recorded where the plan goes."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from jumpcli.plan.choices import ONSET_MAX, gamma_max, landing_fall_m, resolve, torque_capacity_nm
from jumpcli.cli import app
from jumpcli.constants import GRAVITY_MPS2
from jumpcli.errors import InfeasibleError
from jumpcli.plan.motion import bundled_motions, motion_from_text
from jumpcli.plan.planfile import load_plan, save_plan
from jumpcli.plan.planner import plan_motion
from jumpcli.plan.reference import build_reference

runner = CliRunner()

# The keys that define a motion; a bundled file may use nothing else (no tuning keys).
DEFINING_KEYS = {"name", "description", "gait", "initial", "obstacle", "landing", "rotation", "terrain", "physics"}


def _chosen(spec, robot) -> dict[str, float]:
    return {c.key: c.value for c in resolve(spec, robot)[1]}


def test_bundled_motions_keep_only_what_defines_them() -> None:
    """Every bundled motion file uses only defining keys: no takeoff, reference, weights, tracking or run tuning."""
    for name, path in bundled_motions().items():
        keys = set(yaml.safe_load(path.read_text()))
        assert keys <= DEFINING_KEYS, (name, keys - DEFINING_KEYS)


def test_takeoff_horizon_follows_the_gait(robot) -> None:
    """From a stand the paper's 13 x 20 ms; a running gait 17 x 25 ms; a takeoff key in the file wins."""
    stand = motion_from_text("name: a\nlanding: {target: [0.3, 0]}")
    trot = motion_from_text("name: b\ngait: trot\ninitial: {speed: 1.0}\nobstacle: {kind: none, distance: 3.0}\n"
                            "landing: {target: [1.0, 0]}")
    own = motion_from_text("name: c\ntakeoff: {knots: 11}\nlanding: {target: [0.3, 0]}")
    assert (stand.takeoff.knots, stand.takeoff.dt_s) == (13, 0.02)
    assert (trot.takeoff.knots, trot.takeoff.dt_s) == (17, 0.025)
    assert (own.takeoff.knots, own.takeoff.dt_s) == (11, 0.02)
    assert _chosen(stand, robot)["takeoff.knots"] == 13 and "takeoff.knots" not in _chosen(own, robot)


def test_push_rises_until_the_flight_falls_onto_a_platform(robot) -> None:
    """Onto a 0.3 m box the paper's push does not even reach the top; the chosen push's reference apex is at
    least landing_fall_m() above the touchdown COM height, and the least such push on the 0.025 grid."""
    spec = motion_from_text("name: up\nlanding: {target: [0.7, 0]}\n"
                            "terrain: {platforms: [{x: [0.4, 1.4], y: [-0.6, 0.6], height: 0.3}]}")
    with pytest.raises(InfeasibleError, match="apex"):
        build_reference(spec, robot)                     # the paper's 0.45 as it stands
    chosen, choices = resolve(spec, robot)
    ref = build_reference(chosen, robot)
    z_lo, vz = ref.liftoff_pos_m[2], ref.liftoff_vel_mps[2]
    apex = z_lo + vz * vz / (2 * GRAVITY_MPS2)
    z_td = ref.target_com_world_m[2]
    assert apex >= z_td + landing_fall_m() - 1e-9
    gamma = {c.key: c.value for c in choices}["reference.gamma"]
    assert gamma > 0.45 and gamma <= gamma_max(spec, robot)
    # One step less would not: its apex does not fall onto the landing, or its feet clip the box's edge (in the
    # reference's flight, or in the one from the liftoff the legs reach: liftoff_within_reach).
    import dataclasses

    from jumpcli.plan.choices import GAMMA_STEP, flight_clearance_problem, liftoff_within_reach, stance_footholds_xy_m

    lower = dataclasses.replace(chosen, reference=dataclasses.replace(chosen.reference, gamma=gamma - GAMMA_STEP))
    try:
        r = build_reference(lower, robot)
    except InfeasibleError:
        return
    apex_lower = r.liftoff_pos_m[2] + r.liftoff_vel_mps[2] ** 2 / (2 * GRAVITY_MPS2)
    footholds = stance_footholds_xy_m(lower, r.feet0_world_m)
    clips = flight_clearance_problem(lower, robot, r.liftoff_pos_m, r.liftoff_vel_mps, r.flight_time_s,
                                     r.x0[:2], r.target_com_world_m[:2], footholds)
    feet0 = np.array([r.x0[0], r.x0[1], 0.0])                      # the start's ground under the COM
    reachable = liftoff_within_reach(r.liftoff_pos_m, r.liftoff_vel_mps, r.flight_time_s, feet0, robot,
                                     r.target_com_world_m[:2], z_td)
    clips = clips or flight_clearance_problem(lower, robot, *reachable, r.x0[:2], r.target_com_world_m[:2], footholds)
    assert apex_lower < z_td + landing_fall_m() or clips is not None


def test_a_flip_gets_a_push_whose_spin_the_landing_can_stop(robot) -> None:
    """A backflip in place: the paper's push would lift off spinning faster than the feet's landing torque
    stops within the upright tilt; the chosen push lifts off no faster than that."""
    from jumpcli.constants import UPRIGHT_TILT_MAX_DEG

    spec = motion_from_text("name: bf\nrotation: {axis: pitch, angle_deg: -360}")
    chosen = resolve(spec, robot)[0]
    ref = build_reference(chosen, robot)
    axis = np.array([0.0, 1.0, 0.0])
    I_axis = float(axis @ robot.inertia_body_kgm2 @ axis)
    cap = float(torque_capacity_nm(axis, np.array(robot.weight_n), np.array(4), robot, 140.0, 1.5))
    spin_max = math.sqrt(2.0 * cap / I_axis * math.radians(UPRIGHT_TILT_MAX_DEG))
    assert abs(ref.liftoff_vel_mps[2]) > 0 and abs(ref.x_ref[-1, 9:12] @ axis) <= spin_max + 1e-9
    paper = build_reference(spec, robot)
    assert abs(paper.x_ref[-1, 9:12] @ axis) > spin_max      # the paper's push would not do
    assert chosen.reference.gamma > spec.reference.gamma


def test_the_spin_starts_as_late_as_half_the_feet_torque_allows(robot) -> None:
    """A barrel roll's onset is the latest (<= ONSET_MAX) at which the spin-up needs at most half the stance
    feet's roll torque; a later onset would need more; an explicit onset wins."""
    spec = motion_from_text("name: roll\nrotation: {axis: roll, angle_deg: 360}")
    chosen = resolve(spec, robot)[0]
    onset = chosen.rotation.onset
    assert 0.0 < onset <= ONSET_MAX
    ref = build_reference(chosen, robot)
    K, dt = chosen.takeoff.intervals, chosen.takeoff.dt_s
    k0 = int(round(onset * K))
    alpha = (ref.x_ref[-1, 9] - ref.x_ref[k0, 9]) / ((K - k0) * dt)
    force = np.where(ref.contacts.any(axis=1), ref.f_ref_world_n[..., 2].sum(axis=1), 0.0)
    cap = torque_capacity_nm(np.array([1.0, 0.0, 0.0]), force[k0:], ref.contacts.sum(axis=1)[k0:], robot,
                             140.0, 1.5)
    assert robot.inertia_body_kgm2[0, 0] * abs(alpha) <= 0.5 * cap.min() + 1e-9
    own = motion_from_text("name: roll2\nrotation: {axis: roll, angle_deg: 360, onset: 0.2}")
    assert resolve(own, robot)[0].rotation.onset == 0.2 and "rotation.onset" not in _chosen(own, robot)


def test_a_go1_flip_takes_the_latest_onset_within_the_whole_feet_torque(robot) -> None:
    """On the Go1 no push leaves a flip's spin-up half the stance feet's torque at a liftoff spin its landing
    stops (its best onset needs 0.65 of it): the flip is planned with the latest onset within all of it, which the
    capacity allows (it already carries the push), and the choice says so. The Mini Cheetah's flip keeps half."""
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params

    text = "name: bf\nrotation: {axis: pitch, angle_deg: -360}"
    desc = resolve_robot("go1")
    go1 = robot_params(desc)
    spec = motion_from_text(text, robot=desc)
    chosen, choices = resolve(spec, go1)
    rule = {c.key: c.rule for c in choices}["rotation.onset"]
    ref = build_reference(chosen, go1)
    K, dt = chosen.takeoff.intervals, chosen.takeoff.dt_s
    k0 = int(round(chosen.rotation.onset * K))
    alpha = (ref.x_ref[-1, 10] - ref.x_ref[k0, 10]) / ((K - k0) * dt)
    force = np.where(ref.contacts.any(axis=1), ref.f_ref_world_n[..., 2].sum(axis=1), 0.0)
    cap = torque_capacity_nm(np.array([0.0, 1.0, 0.0]), force[k0:], ref.contacts.sum(axis=1)[k0:], go1,
                             chosen.physics.f_max_n, chosen.physics.mu)
    share = go1.inertia_body_kgm2[1, 1] * abs(alpha) / cap.min()
    assert 0.5 < share <= 1.0 + 1e-9 and "none does at this push" in rule
    # A later onset would need more than all of it.
    later = dataclasses.replace(chosen, rotation=dataclasses.replace(chosen.rotation, onset=(k0 + 1) / K))
    ref_l = build_reference(later, go1)
    alpha_l = (ref_l.x_ref[-1, 10] - ref_l.x_ref[k0 + 1, 10]) / ((K - k0 - 1) * dt)
    assert go1.inertia_body_kgm2[1, 1] * abs(alpha_l) > cap[1:].min()
    mc_rule = {c.key: c.rule for c in resolve(motion_from_text(text), robot)[1]}["rotation.onset"]
    assert "none does" not in mc_rule


def test_explicit_keys_win(robot) -> None:
    """A push given in the file is used as given, and not reported as a choice."""
    spec = motion_from_text("name: p\nlanding: {target: [0.4, 0]}\nreference: {gamma: 0.52}")
    chosen, choices = resolve(spec, robot)
    assert chosen.reference.gamma == 0.52 and "reference.gamma" not in {c.key for c in choices}


@pytest.mark.parametrize("text,pattern", [
    ("name: far\nlanding: {target: [3.0, 0]}", r"no push within the robot's limits does this motion.*"
                                               r"(horizontal reach|physics\.mu)"),
    ("name: high\nlanding: {target: [0.2, 0.0, 1.5]}", r"above the highest apex the legs can push to"),
    ("name: hop\nlanding: {target: [0.2, 0.0, 0.4]}", r"landing\.target: touchdown COM height 0\.610 m above the "
                                                     r"ground there .* is more than the feet reach down, 0\.319 m"),
    ("name: sink\nlanding: {target: [0.3, 0.0, -0.25]}", r"landing\.target: touchdown COM height -0\.0[0-9]+ m above the "
                                                      r"ground there .* is not above half the trunk's height, 0\.050 m"),
    ("name: edge\nlanding: {target: [0.5, 0]}\nterrain: {platforms: [{x: [0.35, 1.3], y: [-1, 1], height: 0.25}]}",
     r"foot H[RL] would land at .* within .* m of ground"),
    ("name: gapland\nlanding: {target: [0.6, 0]}\nterrain: {gaps: [{x: [0.3, 0.5]}]}", r"foot H[RL] would land .* gap"),
    ("name: near\nlanding: {target: [0.55, 0]}\nterrain: {platforms: [{x: [0.25, 1.25], y: [-1, 1], height: 0.29}]}",
     r"strongest physics\.f_max allows \(reference\.gamma .*too low over platform 'platform0' \(its near edge, "
     r"x = 0\.25 m, is 0\.03 m ahead of the front feet at the start.* try terrain\.platforms\[0\] and the target"),
    # The strongest push fails on the spin alone: the turn is the key to change.
    ("name: roll\nlanding: {target: [0.3, 0]}\nrotation: {axis: roll, angle_deg: 1080}",
     r"rotation\.angle_deg: no push within the robot's limits does this motion: .*strongest .*cannot build up the spin"),
])
def test_motions_beyond_the_robot_are_refused_naming_the_limit(text: str, pattern: str, robot) -> None:
    """A motion no push can do, or whose feet would land on an edge or in a gap, is refused up front (exit 3)
    with the limit that binds."""
    with pytest.raises(InfeasibleError, match=pattern):
        resolve(motion_from_text(text), robot)


def test_a_jump_onto_a_table_takes_the_push_its_reachable_liftoff_clears(robot, monkeypatch) -> None:
    """platform_jump's reference lifts off beyond the legs' reach (0.11 m above its optimised liftoff): the push its
    reference flight alone clears left the optimised flight 3 cm short of the table, and it was solved again a step up.
    Tested also from the liftoff the legs reach, the chosen push's optimised flight clears: one solve."""
    from jumpcli.plan import planner
    from jumpcli.plan.choices import liftoff_within_reach, raise_push_for_clearance
    from jumpcli.plan.reference import vertical_profile

    spec = motion_from_text(bundled_motions()["platform_jump"].read_text(), "platform_jump")
    chosen = resolve(spec, robot)[0]
    ref = build_reference(chosen, robot)
    feet0 = np.array([ref.x0[0], ref.x0[1], 0.0])
    # The reference itself lifts off on the legs' reach (build_reference), well below the chosen push's own liftoff.
    p, v, T = ref.liftoff_pos_m, ref.liftoff_vel_mps, ref.flight_time_s
    hip_z = float(np.mean(robot.hip_pos_body_m[:, 2]))
    assert math.isclose(float(np.linalg.norm(p + [0.0, 0.0, hip_z] - feet0)), float(np.min(robot.leg_reach_max_m)))
    z_push = vertical_profile(chosen.contacts, chosen.takeoff.dt_s, chosen.reference.beta, chosen.reference.gamma,
                              chosen.physics.f_max_n, robot.mass_kg, 0.0, float(ref.x0[2]))[2][-1]
    assert p[2] < z_push - 0.05
    np.testing.assert_allclose(p[:2] + v[:2] * T, ref.target_com_world_m[:2])     # it lands on the target
    solves = []
    solve = planner.solve_takeoff
    monkeypatch.setattr(planner, "solve_takeoff", lambda *a, **k: solves.append(1) or solve(*a, **k))
    plan = plan_motion(chosen, robot)
    assert len(solves) == 1 and plan.spec.reference.gamma == chosen.reference.gamma
    assert raise_push_for_clearance(plan, robot) is None
    # Within reach the liftoff is the reference's own.
    inside = ref.x0[0:3] + [0.0, 0.0, 0.01]
    assert liftoff_within_reach(inside, ref.liftoff_vel_mps, 0.3, feet0, robot, ref.target_com_world_m[:2],
                                float(ref.target_com_world_m[2]))[2] == 0.3


def test_a_climb_counts_the_feet_from_where_they_stood(robot) -> None:
    """Onto a 14 cm box 9 cm ahead of the front feet: from a stand the feet leave the ground where they stood
    and swing under the hips as the flight tucks them; counted under the hips from liftoff on, the front feet
    were over the box's edge at ground height at every push (refused), though the tracked climb clears it."""
    from jumpcli.plan.choices import flight_clearance_problem, liftoff_within_reach, stance_footholds_xy_m

    spec = motion_from_text("name: up\nlanding: {target: [0.61, 0]}\n"
                            "terrain: {platforms: [{name: box, x: [0.28, 1.28], y: [-0.6, 0.6], height: 0.14}]}")
    chosen = resolve(spec, robot)[0]
    ref = build_reference(chosen, robot)
    footholds = stance_footholds_xy_m(chosen, ref.feet0_world_m)
    np.testing.assert_array_equal(footholds, ref.feet0_world_m[:, :2])
    feet0 = np.array([ref.x0[0], ref.x0[1], 0.0])
    reachable = liftoff_within_reach(ref.liftoff_pos_m, ref.liftoff_vel_mps, ref.flight_time_s, feet0, robot,
                                     ref.target_com_world_m[:2], float(ref.target_com_world_m[2]))
    ends = (ref.x0[:2], ref.target_com_world_m[:2])
    assert flight_clearance_problem(chosen, robot, *reachable, *ends, footholds) is None
    assert "too low over platform 'box'" in flight_clearance_problem(chosen, robot, *reachable, *ends)
    trot = motion_from_text("name: t\ngait: trot\ninitial: {speed: 1.0}\nobstacle: {kind: none, distance: 3.0}\n"
                            "landing: {target: [1.0, 0]}")
    assert stance_footholds_xy_m(trot, np.zeros((4, 2))) is None         # a gait's footholds move


def test_a_hurdle_in_the_way_raises_the_push(robot) -> None:
    """The same jump with a 10 cm hurdle under its path gets a stronger push than on flat ground, and the
    plan's own flight clears the hurdle (feet tucked over it) with the margin."""
    from jumpcli.plan.choices import CLEARANCE_M, flight_clearance_problem, stance_footholds_xy_m

    flat = motion_from_text("name: f\nlanding: {target: [0.7, 0]}")
    hurdle = motion_from_text("name: h\nlanding: {target: [0.7, 0]}\n"
                              "terrain: {hurdles: [{x: [0.3, 0.33], y: [-1, 1], height: 0.10}]}")
    g_flat = resolve(flat, robot)[0].reference.gamma
    plan = plan_motion(hurdle, robot)
    assert plan.spec.reference.gamma > g_flat
    pr = plan.prediction
    assert flight_clearance_problem(plan.spec, robot, pr.liftoff_com_pos_m, pr.liftoff_com_vel_mps, pr.flight_time_s,
                                    plan.X[0, :2], plan.target_landing_m[:2],
                                    stance_footholds_xy_m(plan.spec, plan.reference.feet0_world_m)) is None
    assert CLEARANCE_M > 0


def _flight_like(plan, dvz_mps: float = 0.0, dx_m: float = 0.0):
    """What raise_push_for_clearance reads of ``plan``, its liftoff moved ``dx_m`` along x and ``dvz_mps`` slower
    upwards, the flight to the same touchdown point (moved ``dx_m`` too)."""
    from types import SimpleNamespace

    pr = plan.prediction
    p_lo = pr.liftoff_com_pos_m + np.array([dx_m, 0.0, 0.0])
    v_lo = pr.liftoff_com_vel_mps - np.array([0.0, 0.0, dvz_mps])
    dz = p_lo[2] - float(plan.target_landing_m[2])
    flight_s = (v_lo[2] + math.sqrt(v_lo[2] ** 2 + 2.0 * GRAVITY_MPS2 * dz)) / GRAVITY_MPS2
    v_lo[:2] = (pr.touchdown_com_pos_m[:2] + np.array([dx_m, 0.0]) - p_lo[:2]) / flight_s
    prediction = dataclasses.replace(pr, liftoff_com_pos_m=p_lo, liftoff_com_vel_mps=v_lo, flight_time_s=flight_s)
    return SimpleNamespace(spec=plan.spec, reference=plan.reference, X=plan.X, prediction=prediction,
                           choices=plan.choices, target_landing_m=plan.target_landing_m)


def test_the_push_is_raised_by_what_the_measured_shortfall_asks_for(robot) -> None:
    """A flight short of clearing a hurdle is planned again at the push its shortfall asks for: more push for a
    larger shortfall, from the reference's lift per push the first time, then from the secant of the measured
    plans (to the nearest step), a step where it comes down with a foot over the hurdle; a raise that did not lift
    it, or too many raises, is refused; a push the file gives stands."""
    from jumpcli.plan.choices import (DOWN_ON_BOX_RAISES, GAMMA_STEP, PUSH_RAISES_MAX, flight_clearance_shortfall_m,
                                      raise_push_for_clearance, stance_footholds_xy_m)

    hurdle = motion_from_text("name: h\nlanding: {target: [0.7, 0]}\n"
                              "terrain: {hurdles: [{x: [0.3, 0.33], y: [-1, 1], height: 0.10}]}")
    plan = plan_motion(hurdle, robot)
    g0 = plan.spec.reference.gamma
    assert raise_push_for_clearance(plan, robot) is None

    def shortfall(flight) -> float:
        pr = flight.prediction
        return flight_clearance_shortfall_m(flight.spec, robot, pr.liftoff_com_pos_m, pr.liftoff_com_vel_mps,
                                            pr.flight_time_s, flight.X[0, :2], flight.target_landing_m[:2],
                                            stance_footholds_xy_m(flight.spec, flight.reference.feet0_world_m))

    assert shortfall(plan) <= 0.0
    low = _flight_like(plan, dvz_mps=0.2)
    d = shortfall(low)
    assert d > 0.0
    # The shortfall is not monotone in the liftoff's speed (the feet swing in from their footholds over the tuck
    # time, so which foot crosses the hurdle's edge where moves with the flight's length: 0.2 m/s slower comes
    # 3.1 mm short, 0.3-0.4 clear it, 0.6 comes 11 mm short): the larger shortfall is the next slower flight, in
    # steps of 0.1 m/s, that comes further short.
    lower = next(f for f in (_flight_like(plan, dvz_mps=0.2 + 0.1 * i) for i in range(1, 9)) if shortfall(f) > d)
    spec1, choices1, measured = raise_push_for_clearance(low, robot)
    assert measured == ((g0, d),)
    g1 = spec1.reference.gamma
    assert g1 >= g0 + GAMMA_STEP - 1e-9 and {c.key: c.value for c in choices1}["reference.gamma"] == g1
    assert raise_push_for_clearance(lower, robot)[0].reference.gamma >= g1
    # The secant: a step below this push the flight was one step's lift shorter (the steps it asks for, rounded).
    for steps_asked, steps in ((2.4, 2), (2.6, 3)):
        lift = d / (steps_asked * GAMMA_STEP)
        before = ((round(g0 - GAMMA_STEP, 9), d + lift * GAMMA_STEP),)
        assert raise_push_for_clearance(low, robot, before)[0].reference.gamma == pytest.approx(g0 + steps * GAMMA_STEP)
    with pytest.raises(InfeasibleError, match="did not lift the flight"):
        raise_push_for_clearance(low, robot, ((round(g0 - GAMMA_STEP, 9), d - 0.001),))
    many = tuple((round(g0 - (PUSH_RAISES_MAX - i) * GAMMA_STEP, 9), d + (PUSH_RAISES_MAX - i) * 0.03)
                 for i in range(PUSH_RAISES_MAX))
    with pytest.raises(InfeasibleError, match=f"after {PUSH_RAISES_MAX} raises"):
        raise_push_for_clearance(low, robot, many)
    # Coming down short, the hind feet over a hurdle of 20 cm: a shortfall no push lifts (nan), raised a step, and
    # the next plan's secant is not taken through it.
    tall = motion_from_text("name: h\nlanding: {target: [0.7, 0]}\n"
                            "terrain: {hurdles: [{x: [0.3, 0.33], y: [-1, 1], height: 0.20}]}")
    short_landing = _flight_like(dataclasses.replace(plan, spec=tall), dx_m=-0.19)
    assert shortfall(short_landing) > 0.0
    spec_td, _, measured_td = raise_push_for_clearance(short_landing, robot)
    g_tall = tall.reference.gamma
    assert spec_td.reference.gamma == pytest.approx(g_tall + GAMMA_STEP) and math.isnan(measured_td[0][1])
    assert len(raise_push_for_clearance(low, robot, ((round(g0 - GAMMA_STEP, 9), math.nan),))[2]) == 2
    with pytest.raises(InfeasibleError, match="at touchdown, after"):
        raise_push_for_clearance(short_landing, robot, ((g_tall, math.nan),) * DOWN_ON_BOX_RAISES)
    given = motion_from_text(f"name: h\nlanding: {{target: [0.7, 0]}}\nreference: {{gamma: {g0}}}\n"
                             "terrain: {hurdles: [{x: [0.3, 0.33], y: [-1, 1], height: 0.10}]}")
    low_given = _flight_like(dataclasses.replace(plan, spec=dataclasses.replace(plan.spec, given=given.given)), 0.2)
    assert raise_push_for_clearance(low_given, robot) is None


def test_choices_are_recorded_in_the_plan_file_json_and_summary(tmp_path, robot) -> None:
    """The plan file keeps the choices (loading gives the same planned motion), `plan --json` lists them,
    and the printed summary names each one."""
    plan = plan_motion(motion_from_text("name: bf\nrotation: {axis: pitch, angle_deg: -360}"), robot)
    keys = {c.key for c in plan.choices}
    assert {"takeoff.knots", "takeoff.dt", "reference.gamma", "rotation.onset"} <= keys
    loaded = load_plan(save_plan(plan, tmp_path / "p.npz"))
    assert loaded.choices == plan.choices
    assert loaded.spec.reference == plan.spec.reference and loaded.spec.rotation == plan.spec.rotation
    motion = tmp_path / "bf.yaml"
    motion.write_text("name: bf\nrotation: {axis: pitch, angle_deg: -360}\n")
    out = runner.invoke(app, ["plan", str(motion), "-o", str(tmp_path / "q.npz"), "--json"])
    assert out.exit_code == 0, out.output
    listed = {c["key"]: c for c in json.loads(out.stdout)["choices"]}
    assert listed["reference.gamma"]["value"] == pytest.approx(plan.spec.reference.gamma)
    assert listed["reference.gamma"]["rule"].startswith("the least push")
    text = runner.invoke(app, ["plan", str(motion), "-o", str(tmp_path / "r.npz")], env={"COLUMNS": "120"}).stdout
    assert re.search(r"chosen reference\.gamma\s+0\.\d+: the least push", text)


def test_a_running_takeoff_gets_the_running_rules(robot) -> None:
    """A running jump: half the static sink (beta -0.05), a push from 0.4 up, three times the static tracking
    weights on position and velocity, the spin's static weight kept (omega / rot = vel / pos still holds);
    explicit keys still win, and static jumps keep the paper's."""
    from jumpcli.plan.motion import ReferenceParams, TrackingWeights

    text = ("name: r\ngait: trot\ninitial: {speed: 1.0}\nobstacle: {kind: gap, distance: 2.8, width: 0.25}\n"
            "landing: {target: [1.3, 0]}\n")
    chosen, choices = resolve(motion_from_text(text), robot)
    keys = {c.key: c.value for c in choices}
    assert chosen.reference.beta == keys["reference.beta"] == -0.05
    assert chosen.reference.gamma >= 0.4
    for name in ("pos", "vel"):
        assert getattr(chosen.tracking, name) == pytest.approx(3.0 * getattr(TrackingWeights(), name))
    assert "tracking.omega" not in keys
    w = chosen.tracking
    assert w.omega == TrackingWeights().omega and w.omega / w.rot == pytest.approx(w.vel / w.pos)
    own = resolve(motion_from_text(text + "tracking: {vel: 2.0}\nreference: {beta: -0.1}\n"), robot)[0]
    assert own.tracking.vel == 2.0 and own.reference.beta == -0.1
    static = resolve(motion_from_text("name: s\nlanding: {target: [0.3, 0]}"), robot)[0]
    assert static.reference.beta == ReferenceParams().beta and static.tracking == TrackingWeights()
    # Resolving a resolved motion changes nothing (the trigger re-plans from the nominal plan's motion): a copy,
    # so that the rules run again (resolve returns a motion it resolved itself as it is).
    again = resolve(dataclasses.replace(chosen), robot)[0]
    assert again.tracking == chosen.tracking and again.reference.beta == chosen.reference.beta


def test_default_rate_weights_weigh_a_spin_error_as_the_speed_error_is_weighed() -> None:
    """The NLP's and the tracker's path weights: ``omega / rot = vel / pos`` (docs/method.md sec. 1).

    At the tracker's former omega 10 a bound gave up its hind legs' push for the pitch rate and
    landed 0.22 m short of the platform; the rule is what the defaults must keep.
    """
    from jumpcli.plan.motion import CostWeights, TrackingWeights

    for weights in (CostWeights(), TrackingWeights()):
        assert weights.omega * weights.pos == pytest.approx(weights.vel * weights.rot), type(weights).__name__


@pytest.mark.parametrize("name", sorted(bundled_motions()))
def test_a_resolved_motion_resolves_to_itself(name, robot) -> None:
    """resolve() hands back a motion it resolved (same robot, same start) as it is, with its choices; the rules
    run on a copy of it choose exactly that."""
    from jumpcli.plan.motion import load_motion

    chosen, choices = resolve(load_motion(bundled_motions()[name]), robot)
    same, same_choices = resolve(chosen, robot)
    assert same is chosen and same_choices == choices
    again, again_choices = resolve(dataclasses.replace(chosen), robot)
    assert again is not chosen and again_choices == choices
    for section in ("reference", "rotation", "tracking", "weights", "physics", "takeoff"):
        assert getattr(again, section) == getattr(chosen, section)
