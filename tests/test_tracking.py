"""Closed-loop tracking in MuJoCo (jumpcli.run.track): the bundled static motions land, VBOC beats open loop.

Each rollout costs about half a second of wall time; plans and rollouts are made once per
module and shared.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jumpcli.run.metrics import compute_metrics
from jumpcli.plan.motion import bundled_motions, load_motion, motion_from_text
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.run.rollout import PHASE_TAKEOFF, Rollout, load_rollout, replay, save_rollout, score
from jumpcli.run.track import TrackOptions, run_track

# The bundled static motions (gait "stand"): what the issue asks to land with VBOC.
STATIC_MOTIONS = ("forward_jump", "spin180", "backflip", "barrel_roll", "platform_jump", "platform_spin_off",
                  "gap_jump", "flip")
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
    assert stand == set(STATIC_MOTIONS)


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


def test_the_whole_robot_attitude_steps_as_numpy_does() -> None:
    """_WholeRobotAttitude.advance (its compiled exp of omega dt, then ndarray.dot) is bit for bit
    R @ so3.exp(omega dt), the numpy it replaced: large, small (the series branch) and zero rates,
    and a non-finite one (numpy's own path)."""
    from jumpcli.plan import so3
    from jumpcli.run.track import _WholeRobotAttitude

    rng = np.random.default_rng(12)
    dt = 0.002
    omegas = [rng.normal(scale=s, size=3) for s in (0.01, 1.0, 10.0, 40.0) for _ in range(50)]
    omegas += [np.zeros(3), np.array([1e-3, 0.0, 0.0]), np.array([np.inf, 0.0, 0.0])]
    att = _WholeRobotAttitude(dt)
    R0 = so3.exp(np.array([0.3, -0.2, 1.0]))
    att.anchor(R0, omegas[0])
    R, prev = R0.copy(), omegas[0]
    with np.errstate(invalid="ignore"):                     # the non-finite rate's numpy path
        for omega in omegas[1:] + [omegas[0]]:
            R, prev = R @ so3.exp(prev * dt), omega
            np.testing.assert_array_equal(att.advance(omega), R)
            if not np.isfinite(R).all():
                break
            assert np.array_equal(att.advance(None), R)    # no rate: the estimate held


def test_the_compiled_tick_answers_the_whole_robot_rate_and_attitude_bit_for_bit() -> None:
    """_WholeRobotAttitude.tick (one compiled call on the simulation's centroidal_inputs) answers what
    centroidal_angular_velocity_body and advance do, bit for bit, along random steps of a simulation; before
    the anchor and without advance it answers no attitude; its arrays are read-only."""
    from jumpcli.constants import N_JOINTS
    from jumpcli.plan.terrain import Terrain
    from jumpcli.run.track import _WholeRobotAttitude
    from jumpcli.sim.simulation import Simulation

    sim = Simulation(Terrain())
    sim.reset_to_stand()
    dt = 0.002
    compiled, reference = _WholeRobotAttitude(dt), _WholeRobotAttitude(dt)
    inputs = sim.centroidal_inputs()
    rng = np.random.default_rng(31)
    for j in range(60):
        sim.step(rng.normal(scale=8.0, size=N_JOINTS))
        ms = sim.state()
        omega, R = compiled.tick(inputs, advance=j % 7 != 3)
        expected = sim.centroidal_angular_velocity_body(after_state=True)
        np.testing.assert_array_equal(omega, expected)
        assert not omega.flags.writeable
        if j < 5:
            assert R is None
            continue
        if j == 5:
            compiled.anchor(ms.R_world_body, omega)
            reference.anchor(ms.R_world_body, expected)
            continue
        if j % 7 == 3:
            assert R is None                      # not asked: nothing stepped (nor is the loop's advance called)
            continue
        np.testing.assert_array_equal(R, reference.advance(expected))
        assert not R.flags.writeable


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


def test_delay_reaches_every_phase_not_only_takeoff(plans: dict[str, Plan]) -> None:
    """Open loop ignores the state during takeoff, so a delay can only act through flight and landing:
    delays of 0, 1 and 2 ticks give three different touchdowns, and delay 0 is the undelayed run."""
    plan = plans["forward_jump"]
    runs = {d: run_track(plan, TrackOptions(controller="open-loop", state_delay_ticks=d)) for d in (0, 1, 2)}
    touchdowns = {d: r.metrics.touchdown_com_m for d, r in runs.items()}
    assert len(set(touchdowns.values())) == 3, touchdowns
    np.testing.assert_array_equal(runs[0].qpos, run_track(plan, TrackOptions(controller="open-loop")).qpos)
    # The takeoff itself (open loop, feet down) is the same whatever the delay: the difference comes later.
    lo = runs[0].takeoff_start + int(round(runs[0].metrics.liftoff_time_s / runs[0].ctrl_dt_s)) - 5
    np.testing.assert_array_equal(runs[1].qpos[:lo], runs[0].qpos[:lo])


def test_state_channel_delays_the_estimate_and_passes_the_joints_through() -> None:
    """The channel answers the estimate of delay_ticks ticks ago with the joint readings of now, and the
    same answer (no new noise) when asked twice in one tick."""
    from jumpcli.sim.simulation import Simulation
    from jumpcli.run.track import StateChannel, StateNoise

    sim = Simulation()
    sim.reset_to_stand()
    channel = StateChannel(2, StateNoise(com_vel_mps=0.01), np.random.default_rng(0))
    measured = []
    for _ in range(5):
        ms = sim.state()
        measured.append(ms)
        seen = channel(ms)
        assert channel(ms) is seen
        sim.step(np.full(12, 1.0))
    old, now = measured[-3], measured[-1]
    np.testing.assert_array_equal(seen.state.com_pos_world_m, old.com_pos_world_m)
    np.testing.assert_array_equal(seen.tracking.R_world_body, old.R_world_body)
    assert seen.state.time_s == old.time_s
    assert 0.0 < np.abs(seen.state.com_vel_world_mps - old.com_vel_world_mps).max() < 0.1     # noisy
    np.testing.assert_array_equal(seen.state.com_vel_world_mps, seen.tracking.com_vel_world_mps)
    np.testing.assert_array_equal(seen.state.joint_pos_rad, now.joint_pos_rad)
    assert not np.array_equal(now.joint_pos_rad, old.joint_pos_rad)


def test_a_foot_striking_a_hurdle_fails_the_jump_and_survives_the_file(tmp_path) -> None:
    """A forward jump with a 15 cm hurdle just ahead of the front feet, at the paper's push (which the
    planner would raise to clear it, and here is told not to): the strike is the failure's headline
    (what, where, when), before anything at touchdown, and a saved rollout scores the same."""
    text = bundled_motions()["forward_jump"].read_text() + (
        "reference: {gamma: 0.45}\nterrain:\n  hurdles:\n    - {name: h, x: [0.235, 0.265], y: [-1, 1], height: 0.15}\n")
    r = run_track(plan_motion(motion_from_text(text, "hurdle.yaml")), TrackOptions(controller="vboc"))
    m = r.metrics
    assert not m.success
    assert m.obstacle_strikes and m.failure_reason == m.obstacle_strikes[0]
    assert m.failure_reason.startswith("FR_foot struck hurdle 'h' at x = 0.24 m, t = ")
    assert "(takeoff," in m.failure_reason or "(flight," in m.failure_reason
    loaded = load_rollout(save_rollout(r, tmp_path / "hurdle.npz"))
    assert loaded.metrics.failures == m.failures and loaded.strike_labels == r.strike_labels


def test_the_landing_surface_is_the_targets_patch(vboc_rollouts: dict[str, Rollout]) -> None:
    """gap_jump must touch down past the gap's far edge (and does); the same touchdown judged against a
    surface starting 5 cm beyond it fails, by the distance between them."""
    gap = vboc_rollouts["gap_jump"]
    spec = load_motion(bundled_motions()["gap_jump"])
    far_edge = spec.terrain.gaps[0].x_max_m
    assert gap.landing_region["lo_m"][0] == pytest.approx(far_edge)
    assert gap.metrics.landing_surface_miss_m == 0.0 and gap.metrics.touchdown_com_m[0] > far_edge
    assert vboc_rollouts["forward_jump"].landing_region is None          # flat ground: anywhere
    x_td = gap.metrics.touchdown_com_m[0]
    region = dict(gap.landing_region, lo_m=[x_td + 0.05, None])
    fields = {f.name: getattr(gap, f.name) for f in dataclasses.fields(gap)}
    rescored = score(dict(fields, landing_region=region), gap.status, gap.wall_time_s)
    assert not rescored.success and rescored.landing_surface_miss_m == pytest.approx(0.05)
    assert rescored.failure_reason.startswith("touched down 0.05 m short of the far edge of gap")


def test_the_header_records_the_friction_actually_simulated(plans: dict[str, Plan], tmp_path) -> None:
    """friction_mu None means the motion's physics.mu: the header says which value and where it came from,
    and the scene the rollout stored has that friction on its ground."""
    import mujoco

    plan = plans["forward_jump"]
    spec = plan.spec
    r = run_track(plan, TrackOptions(controller="open-loop"))
    loaded = load_rollout(save_rollout(r, tmp_path / "fwd.npz"))
    assert loaded.options["friction_mu"] is None
    assert loaded.effective["friction_mu"] == spec.physics.mu
    assert loaded.effective["friction_source"] == "motion physics.mu"
    model = mujoco.MjModel.from_xml_string(loaded.scene_mjcf)
    ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    assert model.geom_friction[ground, 0] == pytest.approx(spec.physics.mu)
    bodies = model.body_rootid == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    assert loaded.effective["robot_mass_kg"] == pytest.approx(float(model.body_mass[bodies].sum()))
    other = run_track(plan, TrackOptions(controller="open-loop", friction_mu=0.7))
    assert other.effective == dict(r.effective, friction_mu=0.7, friction_source="track option friction_mu")


def test_touchdown_and_landing_error_recomputed_from_the_file_with_mujoco(vboc_rollouts: dict[str, Rollout],
                                                                          tmp_path) -> None:
    """The headline figure checked independently: the saved rollout's qpos replayed through its own scene
    MJCF in MuJoCo (no jumpcli code) gives the header's touchdown tick, COM, horizontal error and %."""
    import json

    import mujoco

    path = save_rollout(vboc_rollouts["forward_jump"], tmp_path / "fwd.npz")
    with np.load(path, allow_pickle=False) as npz:
        header = json.loads(str(npz["header"]))
        scene = str(npz["scene_mjcf"])
        qpos, qvel = npz["tick.qpos"], npz["tick.qvel"]
    model = mujoco.MjModel.from_xml_string(scene)
    data = mujoco.MjData(model)
    trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot") for leg in ("FR", "FL", "HR", "HL")}
    world_geoms = set(np.flatnonzero(model.geom_bodyid == 0).tolist())

    def foot_down_and_vz(i: int) -> tuple[bool, float, np.ndarray]:
        data.qpos[:], data.qvel[:] = qpos[i], qvel[i]
        mujoco.mj_forward(model, data)
        mujoco.mj_subtreeVel(model, data)
        down = any(data.contact.efc_address[c] >= 0 and {int(g) for g in data.contact.geom[c]} & feet
                   and {int(g) for g in data.contact.geom[c]} & world_geoms for c in range(data.ncon))
        return down, float(data.subtree_linvel[trunk, 2]), data.subtree_com[trunk].copy()

    i = header["takeoff_start"]
    while foot_down_and_vz(i)[0]:                                   # liftoff: the first tick with no foot down
        i += 1
    while True:                                                     # touchdown: a foot down while coming down
        i += 1
        down, vz, com = foot_down_and_vz(i)
        if down and vz < 0.0:
            break
    metrics = header["metrics"]
    assert (i - header["takeoff_start"]) * header["ctrl_dt_s"] == pytest.approx(metrics["touchdown_time_s"], abs=1e-12)
    np.testing.assert_allclose(com, metrics["touchdown_com_m"], rtol=0, atol=1e-12)
    target, start = np.array(header["target_landing_m"]), np.array(header["start_com_m"])
    error_m = float(np.hypot(*(com - target)[:2]))
    assert error_m == pytest.approx(metrics["landing_error_horizontal_m"], rel=1e-12)
    assert 100.0 * error_m / float(np.hypot(*(target - start)[:2])) == pytest.approx(metrics["landing_error_pct"],
                                                                                     rel=1e-12)


def test_a_rollout_file_from_before_strikes_loads_with_none(vboc_rollouts: dict[str, Rollout], tmp_path) -> None:
    """A file written before obstacle strikes, landing regions and effective values were recorded loads,
    with no strike, no landing region, and the same success."""
    import json

    r = vboc_rollouts["gap_jump"]
    path = save_rollout(r, tmp_path / "new.npz")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files if k not in ("tick.strike", "tick.strike_pos_m")}
    header = json.loads(str(arrays["header"]))
    for key in ("strike_labels", "landing_region", "effective"):
        del header[key]
    arrays["header"] = np.array(json.dumps(header))
    old = tmp_path / "old.npz"
    np.savez(old, **arrays)
    loaded = load_rollout(old)
    assert (loaded.strike == -1).all() and loaded.strike.shape == (r.n_ticks,) and loaded.strike_labels == ()
    assert loaded.landing_region is None and loaded.effective is None
    assert loaded.metrics.success == r.metrics.success and loaded.metrics.landing_surface_miss_m is None
