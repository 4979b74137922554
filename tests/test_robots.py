"""Robots as data: robot files, what is derived from their MJCFs, the same motions on two robots, a mesh robot."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from jumpcli.robots import params as rules
from jumpcli.batch import expand_cases, load_sweep, summarise
from jumpcli.cli import app
from jumpcli.errors import InputError
from jumpcli.plan.motion import bundled_motions, gait_schedule, load_motion, motion_from_text
from jumpcli.plan.planfile import save_plan
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params
from jumpcli.robots.description import bundled_robots, load_robot_file, resolve_robot
from jumpcli.sim.simulation import Simulation
from jumpcli.sim.scene import build_scene_xml, compile_scene_xml
from jumpcli.sim.measure import measure_robot
from jumpcli.sim.geometry import robot_geoms
from jumpcli.plan.terrain import Terrain
from jumpcli.run.track import TrackOptions, run_track

runner = CliRunner()
MESH_ROBOT = Path(__file__).parent / "models" / "mesh_quadruped.yaml"
ROBOTS = ("mini_cheetah", "go1")


@pytest.fixture(scope="module")
def plans() -> dict[tuple[str, str], Plan]:
    """A forward jump and a 180 deg spin, each planned for both bundled robots from the same motion file."""
    return {(robot, motion): plan_motion(load_motion(bundled_motions()[motion], robot=resolve_robot(robot)))
            for robot in ROBOTS for motion in ("forward_jump", "spin180")}


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("motion", ("forward_jump", "spin180"))
def test_the_same_motion_file_lands_on_both_robots(plans: dict, robot: str, motion: str) -> None:
    """The bundled forward jump and spin, planned for each robot with its own defaults, land with VBOC on target."""
    plan = plans[(robot, motion)]
    assert plan.spec.robot.name == robot
    choices = {c.key: c.value for c in plan.choices}
    assert choices["physics.f_max"] == robot_params(plan.spec.robot).f_max_default_n
    m = run_track(plan, TrackOptions()).metrics
    assert m.success, m.failures
    if motion == "forward_jump":
        assert m.landing_error_pct < 5.0
    else:
        assert float(np.hypot(*m.landing_error_m[:2])) < 0.05


def test_rules_reproduce_the_mini_cheetahs_tuned_values() -> None:
    """Every rule gives the Mini Cheetah the number it was tuned with (to 2 %): nothing of it is typed in the code."""
    mc = robot_params(resolve_robot("mini_cheetah"))
    assert (mc.f_max_default_n, mc.landing_force_max_n, mc.gait_f_max_n) == (140.0, 160.0, 150.0)
    assert (mc.top_speed_mps, mc.gait_period_s) == (1.3, 0.25)
    kp, kd = mc.flight_gains
    skp, skd = mc.settle_gains
    ckp, ckd = mc.swing_cartesian_gains
    for got, want in ((kp[0], 40.0), (kd[0], 1.0), (skp[0], 80.0), (skd[0], 2.0), (ckp[0], 2000.0), (ckd[0], 40.0),
                      (mc.landing_stance_kd, 0.3), (mc.crouch_depth_m, 0.08), (mc.gait_swing_height_m, 0.08),
                      (mc.takeoff_swing_height_m, 0.06), (mc.retract_length_m, 0.20), (mc.tuck_length_m, 0.12),
                      (mc.raibert_max_m, 0.15), (mc.min_hip_height_m, 0.15), (mc.min_start_hip_height_m, 0.10),
                      (mc.landing_leg_length_m, 0.33), (float(mc.leg_reach_max_m[0]), 0.322),
                      (mc.com_height_stand_m, 0.29)):
        assert got == pytest.approx(want, rel=0.02)
    assert mc.payload_box_m == pytest.approx((0.3, 0.09, 0.05), rel=0.03)


def test_go1_derives_its_own_numbers_from_its_mjcf() -> None:
    """Go1's facts come from its MJCF: 12.74 kg, servos' force ranges as torque limits, heavier legs, stiffer gains."""
    go1, mc = robot_params(resolve_robot("go1")), robot_params(resolve_robot("mini_cheetah"))
    assert go1.leg_names == ("FR", "FL", "RR", "RL") and go1.joint_names[:3] == ("FR_hip_joint", "FR_thigh_joint",
                                                                                 "FR_calf_joint")
    assert go1.mass_kg == pytest.approx(12.74, rel=0.01)
    np.testing.assert_allclose(go1.torque_limit_nm, np.tile([23.7, 23.7, 35.55], 4))
    assert list(go1.leg_front) == [True, True, False, False] and list(go1.leg_left) == [False, True, False, True]
    # The knee is knee-limited at the stand pose: tau / horizontal knee-to-foot distance, 0.213 sin(0.9) m.
    assert float(go1.force_bound_n[0]) == pytest.approx(35.55 / (0.213 * math.sin(0.9)), rel=1e-6)
    assert go1.f_max_default_n == 170.0 and go1.top_speed_mps == 1.25       # 0.92 of 184 N in the crouch, to 5 N
    assert go1.flight_gains[0][0] > 3 * mc.flight_gains[0][0]       # 3.4x the reflected inertia, same bandwidth
    assert go1.leg_reach_max_m[0] == pytest.approx(2 * 0.213 * math.cos(rules.PLANNER_KNEE_FLEXION_RAD / 2) + 0.023)


def test_a_go1_lateral_jump_keeps_its_abduction_joints_within_their_range() -> None:
    """The 40-jump study's 0.4 m lateral jump on the Go1 lands upright with VBOC. Its trunk rolls against the legs'
    lean as it pushes (the abduction joints turn 2-3 times as far as the single rigid body's legs lean; measured
    from the MJCF, more than 1 on both robots), and a plan that left that out drove the Go1's abduction joints
    into their 49 deg stops before liftoff: it left the ground rolling at 2.4 rad/s and landed on its back
    (12 % off). It lands 5 % off now: the flight's legs, swung to the landing pose, still roll its trunk by
    tens of degrees and a foot touches down early."""
    plan = plan_motion(motion_from_text("name: lateral\nrobot: go1\nlanding: {target: [0.0, 0.4]}\n"
                                        "reference: {beta: -0.1, gamma: 0.45}\n"))
    rollout = run_track(plan, TrackOptions())
    m = rollout.metrics
    assert m.success, m.failures
    takeoff = rollout.phase == 1
    abduction = rollout.qpos[takeoff][:, 7:19:3]
    assert np.max(np.abs(abduction)) < robot_params(resolve_robot("go1")).joint_range_rad[0, 1]
    for name in ROBOTS:
        assert np.all(robot_params(resolve_robot(name)).abduction_per_lean > 1.5), name



def test_a_go1_barrel_roll_leaves_the_ground_rolling_and_lands_upright() -> None:
    """The bundled barrel roll on the Go1 lands upright with VBOC. Over its planted feet the robot's roll turns its
    abduction joints 3.1 times as far as the single rigid body rolls (its trunk carries the roll nearly alone;
    measured from the MJCF, 2.1 on the Mini Cheetah), and the plan's attitude trails the robot's by half an
    interval's change of roll rate (forward Euler): a plan that left both out lifted off at 21 deg of roll, its
    abduction joints in their 49 deg stops with the feet still down, and the robot left the ground at 2.4 of its
    planned 11 rad/s and landed on its back. Its legs still down after the plan's end are pulled in, not left limp:
    limp, they stood on the ground while the trunk's spin drove the joints into the stops."""
    plan = plan_motion(load_motion(bundled_motions()["barrel_roll"], robot=resolve_robot("go1")))
    rollout = run_track(plan, TrackOptions())
    m = rollout.metrics
    assert m.success, m.failures
    liftoff = int(np.flatnonzero(rollout.phase == 2)[0])
    sim = Simulation(robot=resolve_robot("go1"))
    sim.data.qpos[:], sim.data.qvel[:] = rollout.qpos[liftoff], rollout.qvel[liftoff]
    mujoco.mj_forward(sim.model, sim.data)
    # The whole robot's roll rate as it leaves the ground: most of the plan's.
    assert abs(sim.centroidal_angular_velocity_body()[0]) > 0.8 * abs(plan.prediction.liftoff_omega_body_radps[0])
    go1, mc = (robot_params(resolve_robot(name)) for name in ("go1", "mini_cheetah"))
    assert np.all(np.abs(go1.abduction_per_roll) > 3.0) and np.all(np.abs(mc.abduction_per_roll) < 2.5)

def test_a_go1_lateral_jump_beyond_its_abductions_reach_lands_rolled_into_its_step() -> None:
    """A 0.63 m lateral jump on the Go1 (1.5 m/s sideways at touchdown) lands upright with VBOC. Its capture step is
    beyond what its abduction joints reach in flight (its legs turn in the world by 0.37 of their joints' turn, the
    trunk rolling back the rest; measured from the MJCF), so the plan lands the whole robot rolled into the step by
    the trunk's roll back over the joints' travel; planned level, it touched down with its trunk rolled away from
    the step and its legs at their stops, and rolled over. The Mini Cheetah's joints reach its steps."""
    go1, mc = (robot_params(resolve_robot(name)) for name in ("go1", "mini_cheetah"))
    assert -0.7 < go1.flight_roll_per_abduction < mc.flight_roll_per_abduction < -0.4
    assert go1.capture_roll_rad(1.0) == 0.0 and go1.capture_roll_rad(1.5) > 0.0 > go1.capture_roll_rad(-1.5)
    assert go1.capture_roll_rad(1.5) == pytest.approx(-go1.flight_roll_per_abduction * 0.863, rel=1e-3)
    assert mc.capture_roll_rad(2.0) == 0.0
    plan = plan_motion(motion_from_text("name: lateral\nrobot: go1\nlanding: {target: [0.13, 0.61]}\n"))
    m = run_track(plan, TrackOptions()).metrics
    assert m.success, m.failures


def test_position_servos_become_torque_motors_in_the_scene() -> None:
    """Go1's scene drives every leg joint by one gear-1 motor limited to the servo's force range, its servo damping
    dropped and its keyframe's set points gone; the authored file keeps its servos."""
    go1 = resolve_robot("go1")
    model = compile_scene_xml(build_scene_xml(Terrain(), 1.0, robot=go1))
    assert model.nu == 12 and np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)
    np.testing.assert_allclose(model.actuator_gear[:, 0], 1.0)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], np.tile([23.7, 23.7, 35.55], 4))
    for name in go1.joint_names:
        j = model.joint(name)
        assert model.dof_damping[j.dofadr[0]] == 0.0 and model.dof_armature[j.dofadr[0]] == pytest.approx(0.01)
    assert np.all(model.key_ctrl == 0.0)
    sim = Simulation(robot=go1)
    np.testing.assert_allclose(sim.torque_limit_nm, np.tile([23.7, 23.7, 35.55], 4))


@pytest.mark.parametrize("robot", ROBOTS)
def test_leg_kinematics_follow_each_robots_joint_signs(robot: str) -> None:
    """Closed-form forward kinematics equal MuJoCo's for random joint angles in range, and the inverse returns them:
    Go1's hip and knee about +y (knee negative) as well as the Mini Cheetah's about -y (knee positive)."""
    sim = Simulation(robot=resolve_robot(robot))
    m, d = sim.model, sim.data
    params = robot_params(sim.robot)
    rng = np.random.default_rng(3)
    qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in sim.robot.joint_names])
    feet = [m.geom(n).id for n in sim.robot.foot_geoms]
    lo, hi = params.joint_range_rad[:, 0], params.joint_range_rad[:, 1]
    for _ in range(20):
        # Around the stand pose (the legs below their hips, where the closed form's branch is), within the ranges.
        q = np.clip(params.stand_joint_pos_rad + rng.uniform(-0.5, 0.5, 12), lo + 0.05, hi - 0.05)
        mujoco.mj_resetData(m, d)
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        R = d.xmat[sim.trunk_body_id].reshape(3, 3)
        centres = (d.geom_xpos[feet] - d.xpos[sim.trunk_body_id]) @ R
        np.testing.assert_allclose(sim.leg_forward_kinematics_body(q), centres, atol=1e-12)
        back, exact = sim.leg_inverse_kinematics_body(centres)
        assert exact.all()
        np.testing.assert_allclose(sim.leg_forward_kinematics_body(back), centres, atol=1e-9)


@pytest.mark.parametrize("robot", ROBOTS)
def test_joint_inertia_is_the_mass_matrix_diagonal(robot: str) -> None:
    """Each leg joint's measured reflected inertia is at least its rotor's armature, the hips' the legs' reflected
    inertia (both the stand pose's joint-space mass-matrix diagonal), and a knee's is the same at any other pose
    (only the shank and the rotor turn about it)."""
    params = robot_params(resolve_robot(robot))
    desc = resolve_robot(robot)
    model = mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
    adr = [model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in desc.joint_names]
    assert params.joint_inertia_kgm2.shape == (12,)
    assert np.all(params.joint_inertia_kgm2 >= model.dof_armature[adr])
    np.testing.assert_array_equal(params.joint_inertia_kgm2[1::3], params.leg_inertia_kgm2)
    data = mujoco.MjData(model)
    lo, hi = params.joint_range_rad[:, 0], params.joint_range_rad[:, 1]
    joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in desc.joint_names]
    data.qpos[model.jnt_qposadr[joints]] = lo + (hi - lo) * np.random.default_rng(2).uniform(0.1, 0.9, 12)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    np.testing.assert_allclose(full[adr[2::3], adr[2::3]], params.joint_inertia_kgm2[2::3], rtol=1e-9)


@pytest.mark.parametrize("robot", ROBOTS)
def test_stance_torque_maps_equal_the_per_pose_maps(robot: str) -> None:
    """The torque maps of many poses at once (the takeoff NLP's bounds) are torque_maps(inverse(...)) pose by pose,
    bit for bit, at random leg targets about the stand pose and random attitudes."""
    from jumpcli.plan import so3

    params = robot_params(resolve_robot(robot))
    legs = params.legs
    rng = np.random.default_rng(5)
    centres = (params.foot_pos_stand_body_m + params.com_in_trunk_m)[None] + rng.uniform(-0.08, 0.08, (30, 4, 3))
    R = np.array([so3.exp(rng.normal(scale=0.6, size=3)) for _ in range(30)])
    scale = rng.uniform(0.5, 2.0, 12) / params.torque_limit_nm
    batched = legs.stance_torque_maps(centres, R, params.foot_radius_m, scale)
    for n in range(30):
        q, _ = legs.inverse(centres[n])
        assert np.array_equal(batched[n], legs.torque_maps(q, R[n], params.foot_radius_m, scale))


def test_gaits_pair_the_legs_by_where_they_are() -> None:
    """A trot pairs front-right with hind-left and a bound the front legs, whatever the robot file's leg order."""
    for robot in (*ROBOTS, str(MESH_ROBOT)):
        p = robot_params(resolve_robot(robot))
        trot, bound = gait_schedule("trot", 4, p.leg_front, p.leg_left), gait_schedule("bound", 4, p.leg_front,
                                                                                        p.leg_left)
        fr, hl = p.leg_index(True, False), p.leg_index(False, True)
        assert trot[0, fr] and trot[0, hl] and trot[0].sum() == 2 and not trot[-1, fr] and trot[-1].sum() == 2
        assert list(bound[0]) == list(p.leg_front) and list(bound[-1]) == list(~p.leg_front)


def _robot_copy(tmp_path: Path, edits: dict[str, object] | None = None, drop: tuple[str, ...] = ()) -> Path:
    """Go1's robot file in ``tmp_path`` (its MJCF beside it), with fields replaced or dropped."""
    import yaml

    src = bundled_robots()["go1"]
    data = yaml.safe_load(src.read_text())
    (tmp_path / "go1.xml").write_bytes((src.parent / "go1.xml").read_bytes())
    data.update(edits or {})
    for key in drop:
        data.pop(key)
    out = tmp_path / "robot.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def _legs_with(**change: str) -> list[dict]:
    legs = [dict(leg) for leg in resolve_robot("go1").record()["legs"]]
    legs[2].update(change)
    return legs


@pytest.mark.parametrize("edits, drop, field", [
    ({"trunk": "torso"}, (), "trunk"),
    ({}, ("stand_keyframe",), "stand_keyframe"),
    ({"stand_keyframe": "crouch"}, (), "stand_keyframe"),
    ({"actuators": "servo"}, (), "actuators"),
    ({"mjcf": "missing.xml"}, (), "mjcf"),
    ({"colour": "red"}, (), "colour"),
    ({"legs": _legs_with()[:3]}, (), "legs"),
    ({"legs": _legs_with(knee="RR_knee")}, (), "legs[2].knee"),
    ({"legs": _legs_with(foot="RR_thigh")}, (), "legs[2].foot"),
    ({"legs": _legs_with(hip="FR_thigh_joint")}, (), "legs[2].hip"),
    ({"legs": _legs_with(abduction="RR_thigh_joint", hip="RR_hip_joint")}, (), "legs[2]"),
    ({"actuators": "motor"}, ("servo_damping",), "actuators"),
], ids=["trunk", "no-keyframe", "keyframe", "actuators", "mjcf", "unknown-key", "three-legs", "joint", "foot-capsule",
        "joint-twice", "axes", "servos-as-motors"])
def test_bad_robot_files_are_refused_with_exit_2(tmp_path: Path, edits: dict, drop: tuple, field: str) -> None:
    """A robot file that does not describe its MJCF: one line naming the file and the field, exit 2, nothing written."""
    robot = _robot_copy(tmp_path, edits, drop)
    out = tmp_path / "plan.npz"
    result = runner.invoke(app, ["plan", "spin180", "--robot", str(robot), "-o", str(out)])
    assert result.exit_code == 2, result.output
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and str(robot) in line and f" {field}" in line, line
    assert not out.exists()


@pytest.mark.parametrize("old, new, pattern", [
    ('<body name="RL_hip" pos="-0.1881 0.04675 0">', '<body name="RL_hip" pos="nan 0.04675 0">',
     r"mjcf: go1\.xml: pos of body 'RL_hip' is not finite \(\[nan, 0\.04675, 0\.0\]\)"),
    ('damping="2" armature="0.01"', 'damping="2" armature="-1"',
     r"mjcf: go1\.xml: armature of joint '\w+' is negative \(\[-1\.0\]\)"),
    ('diaginertia="0.00478717 0.00460903 0.000709268"', 'diaginertia="0.5 0.00460903 0.000709268"',
     r"mjcf: MuJoCo could not compile .*go1\.xml: Error: inertia must satisfy A \+ B >= C.*; Element name 'FR_thigh'"),
], ids=["nan-pos", "negative-armature", "inertia"])
def test_bad_mjcf_numbers_are_one_line_and_exit_2(tmp_path: Path, old: str, new: str, pattern: str) -> None:
    """A NaN MuJoCo compiles (printing its own warning), a negative armature it takes and then diverges on, an
    inertia it refuses over two lines: each is one line on stderr naming the robot file and the element, exit 2,
    before anything is planned (a subprocess: MuJoCo's own warnings go to the process's stderr)."""
    import subprocess
    import sys

    robot = _robot_copy(tmp_path)
    xml = (tmp_path / "go1.xml").read_text()
    assert old in xml
    (tmp_path / "go1.xml").write_text(xml.replace(old, new, 1))
    out = tmp_path / "plan.npz"
    run = subprocess.run([sys.executable, "-m", "jumpcli", "plan", "spin180", "--robot", str(robot), "-o", str(out)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and str(robot) in lines[0], run.stderr
    assert __import__("re").search(pattern, lines[0]), lines[0]
    assert not out.exists()


def test_a_motion_names_its_robot_relative_to_itself(tmp_path: Path) -> None:
    """``robot:`` in a motion file is a bundled name or a robot file beside it; a bad one is exit 2 naming the key."""
    folder = tmp_path / "mine"
    folder.mkdir()
    robot = _robot_copy(folder)
    motion = tmp_path / "hop.yaml"
    motion.write_text("name: hop\nrobot: mine/robot.yaml\nlanding: {target: [0.2, 0.0]}\n")
    spec = load_motion(motion)
    assert spec.robot.source == str(folder / "robot.yaml") and spec.robot.leg_names == ("FR", "FL", "RR", "RL")
    assert load_motion(motion, robot=resolve_robot("mini_cheetah")).robot.name == "mini_cheetah"
    with pytest.raises(InputError, match=r"hop2\.yaml: robot: unknown robot 'go2' \(did you mean 'go1'\?\)"):
        motion_from_text("name: hop\nrobot: go2\n", str(tmp_path / "hop2.yaml"))
    # A contact table names the robot's legs: Go1 has no HR.
    with pytest.raises(InputError, match=r"contacts\.HR: unknown key \(known: FR, FL, RR, RL\)"):
        motion_from_text("name: c\nrobot: go1\ncontacts: {FR: '11', FL: '11', HR: '11', HL: '11'}\ntakeoff: {knots: 3}\n")
    assert robot.is_file()


def test_track_refuses_a_plan_made_for_another_robot(tmp_path: Path, plans: dict) -> None:
    """A Mini Cheetah plan tracked with --robot go1 is exit 2 naming both robots; a plan whose robot's MJCF was
    edited since is exit 5; neither writes a rollout."""
    plan_path = save_plan(plans[("mini_cheetah", "spin180")], tmp_path / "mc" / "plan.npz")
    out = tmp_path / "rollout.npz"
    result = runner.invoke(app, ["track", str(plan_path), "--robot", "go1", "-o", str(out)])
    assert result.exit_code == 2, result.output
    assert "planned for robot mini_cheetah, --robot asks for go1" in result.stderr and not out.exists()
    # A robot of one's own, planned for, then its MJCF edited.
    robot = _robot_copy(tmp_path)
    mine = plan_motion(load_motion(bundled_motions()["spin180"], robot=load_robot_file(robot)))
    mine_path = save_plan(mine, tmp_path / "mine" / "plan.npz")
    mjcf = tmp_path / "go1.xml"
    mjcf.write_text(mjcf.read_text() + "<!-- edited -->\n")
    result = runner.invoke(app, ["track", str(mine_path), "-o", str(out)])
    assert result.exit_code == 5, result.output
    assert "now hashes to" in result.stderr and "plan it again" in result.stderr and not out.exists()


def test_robots_lists_the_bundled_robots_with_their_derived_facts() -> None:
    """`jumpcli robots --json` lists both bundled robots with the facts measured from their MJCFs."""
    result = runner.invoke(app, ["robots", "--json"])
    assert result.exit_code == 0, result.output
    rows = {r["name"]: r for r in json.loads(result.stdout)}
    assert set(rows) == set(bundled_robots()) >= set(ROBOTS)
    for name, row in rows.items():
        p = measure_robot(resolve_robot(name))
        assert row["mass_kg"] == pytest.approx(p.mass_kg, abs=1e-4)
        assert row["com_height_stand_m"] == pytest.approx(p.com_height_stand_m, abs=1e-4)
        assert row["f_max_n"] == p.f_max_default_n and row["top_speed_mps"] == p.top_speed_mps
        assert row["legs"] == list(p.leg_names)


def test_a_sweep_varies_the_robot(tmp_path: Path) -> None:
    """``vary: {robot: [...]}`` makes one case per robot, each case's motion naming it; the summary is per robot."""
    sweep = tmp_path / "two.yaml"
    sweep.write_text("name: two\nbase: spin180\ncontrollers: [vboc]\nvary: {robot: [mini_cheetah, go1]}\n")
    cases = expand_cases(load_sweep(sweep))
    assert [motion_from_text(c.motion_text, c.motion_source).robot.name for c in cases] == list(ROBOTS)
    forced = expand_cases(load_sweep(tmp_path / "two.yaml", robot="go1"))
    assert {motion_from_text(c.motion_text, c.motion_source).robot.name for c in forced} == {"go1"}
    rows = [{"controller": "vboc", "robot": r, "success": ok, "landing_error_pct": e, "status": "ok",
             "touchdown_com": [0, 0, 0], "solve_time_ms": 1.0}
            for r, ok, e in (("mini_cheetah", True, 1.0), ("go1", False, 9.0), ("go1", True, 3.0))]
    by = {s.name: s for s in summarise(rows)}
    assert by["vboc on go1"].count == 2 and by["vboc on go1"].mean_error_pct == pytest.approx(6.0)
    assert by["vboc on mini_cheetah"].succeeded == 1


def test_a_mesh_robot_loads_stands_and_is_drawn(tmp_path: Path) -> None:
    """The inline-mesh test robot is measured, stands under joint PD, jumps, and its mesh is drawn in the
    recording at the compiled pose (MuJoCo re-centres the mesh: the vertices move with the geom's frame)."""
    from jumpcli.report.recording import write_recording

    try:
        from rerun.chunk import RrdReader
    except ImportError:           # rerun-sdk 0.32 keeps it in rerun.experimental
        from rerun.experimental import RrdReader

    robot = resolve_robot(str(MESH_ROBOT))
    params = robot_params(robot)
    assert params.mass_kg == pytest.approx(8.252) and params.trunk_box_m == pytest.approx((0.38, 0.098, 0.1))
    sim = Simulation(robot=robot)
    sim.reset_to_stand()
    z0 = float(sim.state().com_pos_world_m[2])
    kp, kd = params.settle_gains
    weight = np.tile([0.0, 0.0, params.weight_n / 4], (4, 1))
    for _ in range(250):
        sim.step(sim.inverse_dynamics_torques(weight, np.ones(4, bool))
                 + sim.joint_pd(params.stand_joint_pos_rad, np.array(kp), np.array(kd)))
    state = sim.state()
    assert state.foot_contact.all() and not state.trunk_contact and abs(state.com_pos_world_m[2] - z0) < 0.01
    mesh = next(g for g in robot_geoms(robot=robot) if g.kind == "mesh")
    model = compile_scene_xml(build_scene_xml(Terrain(), 1.0, robot=robot))
    np.testing.assert_allclose(mesh.pos_m, model.geom_pos[model.geom(mesh.name).id])
    assert abs(mesh.pos_m[0]) > 0.01                  # re-centred: the tapered shell's centre is behind the origin
    plan = plan_motion(motion_from_text("name: hop\nlanding: {target: [0.2, 0.0]}\n", robot=robot))
    rollout = run_track(plan, TrackOptions())
    assert rollout.metrics.success, rollout.metrics.failures
    path = write_recording(tmp_path / "mesh.rrd", plan, [rollout])
    entity = f"/world/vboc/robot/{mesh.body}/{mesh.name}"
    batch = next(c.to_record_batch() for c in RrdReader(path).stream() if c.entity_path == entity and c.is_static)
    verts = np.array(batch.column("Mesh3D:vertex_positions").to_pylist()[0])
    faces = batch.column("Mesh3D:triangle_indices").to_pylist()[0]
    q = np.asarray(mesh.quat_wxyz)
    expected = np.asarray(mesh.pos_m) + mesh.mesh_vertices_m + 2.0 * np.cross(
        q[1:], np.cross(q[1:], mesh.mesh_vertices_m) + q[0] * mesh.mesh_vertices_m)
    np.testing.assert_allclose(verts, expected, atol=1e-6)
    # The shell as authored, in the trunk's frame: its rear face at x = -0.19, its nose at +0.19.
    assert verts[:, 0].min() == pytest.approx(-0.19, abs=1e-5) and verts[:, 0].max() == pytest.approx(0.19, abs=1e-5)
    assert len(faces) == 12


def test_the_robot_files_leg_order_is_the_arrays_order(plans: dict, tmp_path: Path) -> None:
    """The Mini Cheetah with its legs listed FL, FR, HL, HR (not the MJCF's order): the spin plans and lands as
    with the bundled file, every per-leg array in the new order (the joints gathered, not sliced)."""
    import yaml

    src = bundled_robots()["mini_cheetah"]
    data = yaml.safe_load(src.read_text())
    data["legs"] = [data["legs"][i] for i in (1, 0, 3, 2)]
    data["mjcf"] = str(src.parent / data["mjcf"])
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    robot = load_robot_file(path)
    sim = Simulation(robot=robot)
    assert not isinstance(sim._ids.joint_qpos_index, slice)
    base = plans[("mini_cheetah", "spin180")]
    plan = plan_motion(load_motion(bundled_motions()["spin180"], robot=robot))
    np.testing.assert_allclose(plan.reference.feet0_world_m, base.reference.feet0_world_m[[1, 0, 3, 2]], atol=1e-9)
    m, m0 = run_track(plan, TrackOptions()).metrics, run_track(base, TrackOptions()).metrics
    assert m.success and m0.success
    np.testing.assert_allclose(m.touchdown_com_m, m0.touchdown_com_m, atol=5e-3)


def test_a_robot_from_several_files_with_geom_masses_and_a_mass_scale(tmp_path: Path) -> None:
    """A robot whose MJCF includes its actuators from another file and reads its trunk mesh from a mesh folder,
    the trunk's mass from its geom: the scene (compiled from a string) finds both, and a mass scale of 1.2
    scales every body, the geom-massed trunk too."""
    import re
    import yaml

    xml = MESH_ROBOT.with_suffix(".xml").read_text()
    verts = [float(v) for v in re.search(r'vertex="([^"]+)"', xml).group(1).split()]
    faces = [int(v) for v in re.search(r'face="([^"]+)"', xml).group(1).split()]
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "shell.obj").write_text(
        "".join(f"v {verts[i]} {verts[i + 1]} {verts[i + 2]}\n" for i in range(0, len(verts), 3))
        + "".join(f"f {faces[i] + 1} {faces[i + 1] + 1} {faces[i + 2] + 1}\n" for i in range(0, len(faces), 3)))
    xml = re.sub(r'<mesh name="trunk_shell"[^>]*/>', '<mesh name="trunk_shell" file="shell.obj"/>', xml, flags=re.S)
    xml = xml.replace('<compiler angle="radian" autolimits="true"/>',
                      '<compiler angle="radian" autolimits="true" meshdir="meshes"/>')
    xml = re.sub(r'(<body name="trunk"[^>]*>\s*<freejoint name="root"/>)\s*<inertial [^>]*/>', r"\1", xml)
    actuators = re.search(r"<actuator>.*?</actuator>", xml, flags=re.S).group(0)
    xml = xml.replace(actuators, '<include file="actuators.xml"/>')
    (tmp_path / "actuators.xml").write_text(f"<mujoco>{actuators}</mujoco>\n")
    (tmp_path / "robot.xml").write_text(xml)
    data = yaml.safe_load(MESH_ROBOT.read_text())
    data["mjcf"] = "robot.xml"
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    robot = load_robot_file(tmp_path / "robot.yaml")
    authored = mujoco.MjModel.from_xml_path(str(tmp_path / "robot.xml"))
    trunk = authored.body("trunk").id
    assert authored.body_mass[trunk] > 1.0                    # from the mesh's volume at MuJoCo's default density
    from jumpcli.sim.scene import RobotVariant

    heavy = Simulation(robot=robot, variant=RobotVariant(mass_scale=1.2))
    np.testing.assert_allclose(heavy.model.body_mass[1:], 1.2 * authored.body_mass[1:], rtol=1e-12)
    assert heavy.model.nmesh == 1 and heavy.model.mesh_vertnum[0] == 8        # the OBJ file, found from the string
    assert robot_params(robot).mass_kg == pytest.approx(authored.body_mass.sum())
