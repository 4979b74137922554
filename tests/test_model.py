"""The Mini Cheetah MJCF against docs/model.md, and the parameters computed from it."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from jumpcli.robots.params import PLANNER_KNEE_FLEXION_RAD, RobotParams
from jumpcli.robots.description import resolve_robot
from jumpcli.sim.measure import measure_robot

MINI_CHEETAH = resolve_robot("mini_cheetah")
MJCF_PATH = MINI_CHEETAH.mjcf_path
FEET, JOINT_NAMES = MINI_CHEETAH.leg_names, MINI_CHEETAH.joint_names
# Body-frame side of each leg (docs/model.md): +1 left, -1 right.
LEG_SIDE_SIGN = (-1, 1, -1, 1)

# docs/model.md values, typed here on purpose: the tests check the model against the doc.
DOC_TOTAL_MASS_KG = 8.912
DOC_TRUNK_INERTIA_KGM2 = (0.011253, 0.036203, 0.042673)
DOC_WHOLE_INERTIA_KGM2 = (0.074, 0.258, 0.298)
DOC_HIP_TO_FOOT_STAND_M = 0.2815
DOC_THIGH_M, DOC_SHANK_M, DOC_KNEE_Y_OFFSET_M = 0.209, 0.195, 0.004
# The doc's whole-robot inertia is "about" these values; the model matches them to 0.1 %.
WHOLE_INERTIA_REL_TOL = 0.02


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MJCF_PATH))


@pytest.fixture(scope="module")
def stand(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    mujoco.mj_forward(model, data)
    return data


@pytest.fixture(scope="module")
def params() -> RobotParams:
    return measure_robot(MINI_CHEETAH)


def test_mjcf_loads_with_expected_structure(model: mujoco.MjModel) -> None:
    """The MJCF compiles to one floating trunk with 12 hinge joints and 12 motors."""
    assert (model.nq, model.nv, model.nu) == (19, 18, 12)
    assert model.body("trunk").id == 1
    for name in JOINT_NAMES:
        assert model.jnt_type[model.joint(name).id] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.actuator_trnid[model.actuator(name).id, 0] == model.joint(name).id


def test_angles_are_radians(model: mujoco.MjModel) -> None:
    """Every joint range spans more than 1 rad, so the file was not read in degrees."""
    for name in JOINT_NAMES:
        lo, hi = model.jnt_range[model.joint(name).id]
        assert hi - lo > 1.0, name


def test_total_mass(model: mujoco.MjModel, params: RobotParams) -> None:
    """Trunk, legs and rotors weigh 8.912 kg within 0.5 %."""
    assert model.body_mass.sum() == pytest.approx(DOC_TOTAL_MASS_KG, rel=0.005)
    assert params.mass_kg == pytest.approx(model.body_mass.sum(), rel=1e-12)


def test_trunk_inertia_is_mh(model: mujoco.MjModel) -> None:
    """The trunk has MH's mass and diagonal inertia with its COM at the trunk origin."""
    trunk = model.body("trunk").id
    assert model.body_mass[trunk] == pytest.approx(3.3)
    np.testing.assert_allclose(model.body_inertia[trunk], DOC_TRUNK_INERTIA_KGM2, rtol=1e-9)
    np.testing.assert_allclose(model.body_ipos[trunk], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(model.body_iquat[trunk]), [1, 0, 0, 0], atol=1e-12)


def test_link_coms_follow_mh(model: mujoco.MjModel) -> None:
    """Thigh COMs sit 16 mm inboard of the hip and shank COMs 61 mm below the knee, not at the foot."""
    for leg, side in zip(FEET, LEG_SIDE_SIGN):
        thigh = model.body(f"{leg}_thigh").id
        assert model.body_ipos[thigh, 1] == pytest.approx(-side * 0.016)
        shank = model.body(f"{leg}_shank").id
        assert model.body_ipos[shank, 2] == pytest.approx(-0.061)


def _parallel_axis_inertia(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Whole-robot COM (3,) and inertia about it (3, 3), world axes: plain numpy, no cinert."""
    masses = model.body_mass[1:]
    com = (masses[:, None] * data.xipos[1:]).sum(axis=0) / masses.sum()
    inertia = np.zeros((3, 3))
    for b in range(1, model.nbody):
        rot = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - com
        inertia += rot @ np.diag(model.body_inertia[b]) @ rot.T
        inertia += model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return com, inertia


def test_whole_robot_inertia(model: mujoco.MjModel, stand: mujoco.MjData, params: RobotParams) -> None:
    """The stand-pose inertia matches the doc's diag(0.074, 0.258, 0.298) and a parallel-axis sum."""
    np.testing.assert_allclose(np.diag(params.inertia_body_kgm2), DOC_WHOLE_INERTIA_KGM2,
                               rtol=WHOLE_INERTIA_REL_TOL)
    com, inertia = _parallel_axis_inertia(model, stand)
    rot = stand.xmat[model.body("trunk").id].reshape(3, 3)
    np.testing.assert_allclose(params.inertia_body_kgm2, rot.T @ inertia @ rot, atol=1e-12)
    np.testing.assert_allclose(params.com_in_trunk_m, rot.T @ (com - stand.xpos[1]), atol=1e-12)


def test_left_and_right_legs_mirror(params: RobotParams) -> None:
    """The robot is symmetric about its sagittal plane: COM on it, hips and feet mirrored."""
    assert abs(params.com_in_trunk_m[1]) < 1e-12
    for right, left in ((0, 1), (2, 3)):
        for points in (params.hip_pos_body_m, params.foot_pos_stand_body_m):
            np.testing.assert_allclose(points[right] * [1, -1, 1], points[left], atol=1e-12)
    assert abs(params.inertia_body_kgm2[0, 1]) < 1e-12 and abs(params.inertia_body_kgm2[1, 2]) < 1e-12


def test_hip_to_foot_height_at_stand(model: mujoco.MjModel, stand: mujoco.MjData) -> None:
    """At stand each foot centre is 0.2815 m below its hip axis (within 5 mm)."""
    for leg in FEET:
        hip_z = stand.xanchor[model.joint(f"{leg}_hip").id, 2]
        foot_z = stand.site_xpos[model.site(f"{leg}_foot").id, 2]
        assert hip_z - foot_z == pytest.approx(DOC_HIP_TO_FOOT_STAND_M, abs=0.005)


def test_stand_keyframe_puts_feet_on_the_ground(stand: mujoco.MjData, params: RobotParams) -> None:
    """The stand keyframe's sphere feet touch z = 0, so its COM height is com_height_stand_m."""
    feet_bottom_z = np.array([stand.site(f"{leg}_foot").xpos[2] for leg in FEET]) - params.foot_radius_m
    np.testing.assert_allclose(feet_bottom_z, 0.0, atol=1e-6)
    assert params.com_height_stand_m == pytest.approx(stand.subtree_com[1, 2], abs=1e-6)
    np.testing.assert_allclose(params.foot_pos_stand_body_m[:, 2], -params.com_height_stand_m, atol=1e-12)


def test_joint_signs(model: mujoco.MjModel) -> None:
    """Positive hip swings the foot forward and positive knee flexes (brings the foot to the hip)."""
    data = mujoco.MjData(model)
    foot, hip = model.site("FL_foot").id, model.joint("FL_hip").id

    def foot_rel_hip(q_hip: float, q_knee: float) -> np.ndarray:
        data.qpos[:] = model.qpos0
        data.qpos[model.jnt_qposadr[hip]] = q_hip
        data.qpos[model.jnt_qposadr[model.joint("FL_knee").id]] = q_knee
        mujoco.mj_kinematics(model, data)
        return data.site_xpos[foot] - data.xanchor[hip]

    assert foot_rel_hip(0.3, 0.5)[0] > foot_rel_hip(0.0, 0.5)[0] + 0.05
    assert np.linalg.norm(foot_rel_hip(0.0, 1.2)) < np.linalg.norm(foot_rel_hip(0.0, 0.5))


def test_feet_have_friction(model: mujoco.MjModel) -> None:
    """Foot spheres use condim 3 with positive sliding friction and radius 0.019 m."""
    for leg in FEET:
        geom = model.geom(f"{leg}_foot").id
        assert model.geom_condim[geom] == 3
        assert model.geom_friction[geom, 0] > 0
        assert model.geom_size[geom, 0] == pytest.approx(0.019)


def test_torque_limits(model: mujoco.MjModel, params: RobotParams) -> None:
    """Motors clamp at 17 / 17 / 26 N m (abad, hip, knee), in command and in force."""
    expected = dict(abad=17.0, hip=17.0, knee=26.0)
    for name in JOINT_NAMES:
        act = model.actuator(name).id
        limit = expected[name.split("_")[1]]
        np.testing.assert_allclose(model.actuator_ctrlrange[act], [-limit, limit])
        np.testing.assert_allclose(model.actuator_forcerange[act], [-limit, limit])
        assert model.actuator_ctrllimited[act] and model.actuator_forcelimited[act]
    np.testing.assert_allclose(params.torque_limit_nm, np.tile([17.0, 17.0, 26.0], 4))


def test_stand_keyframe_within_joint_ranges(model: mujoco.MjModel, params: RobotParams) -> None:
    """The stand angles (0, -0.8, 1.6) per leg lie inside every joint range."""
    np.testing.assert_allclose(params.stand_joint_pos_rad, np.tile([0.0, -0.8, 1.6], 4))
    for name, q in zip(JOINT_NAMES, params.stand_joint_pos_rad):
        lo, hi = model.jnt_range[model.joint(name).id]
        assert lo < q < hi, name


def test_leg_reach_from_knee_limit(model: mujoco.MjModel, params: RobotParams) -> None:
    """leg_reach_max_m is the straight-down hip-to-contact distance at PLANNER_KNEE_FLEXION_RAD."""
    centre = math.sqrt(DOC_KNEE_Y_OFFSET_M**2 + DOC_THIGH_M**2 + DOC_SHANK_M**2
                       + 2 * DOC_THIGH_M * DOC_SHANK_M * math.cos(PLANNER_KNEE_FLEXION_RAD))
    np.testing.assert_allclose(params.leg_reach_max_m, centre + params.foot_radius_m, atol=1e-9)
    assert 0.30 <= params.leg_reach_max_m[0] <= 0.325
    knee_lo, knee_hi = model.jnt_range[model.joint("FR_knee").id]
    assert knee_lo < PLANNER_KNEE_FLEXION_RAD < params.stand_joint_pos_rad[2] < knee_hi
    # The stand leg must be inside the bound with room to push.
    stand_leg = np.linalg.norm(params.foot_pos_stand_body_m - params.hip_pos_body_m, axis=1)
    assert np.all(stand_leg < params.leg_reach_max_m - 0.01)
