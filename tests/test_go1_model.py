"""The bundled Go1-class MJCF against the public facts it was written from, and standing on it."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import jumpcli

GO1_MJCF = Path(jumpcli.__file__).resolve().parent / "robots" / "go1" / "go1.xml"

# Public facts of the MuJoCo Menagerie model unitree_go1/go1.xml (google-deepmind/mujoco_menagerie),
# typed here on purpose: the tests check our own file against them.
MENAGERIE_TOTAL_MASS_KG = 12.74
MENAGERIE_LEGS = ("FR", "FL", "RR", "RL")
MENAGERIE_BODY_MASS_KG = {"trunk": 5.204, "hip": 0.68, "thigh": 1.009, "calf": 0.195862}
MENAGERIE_TRUNK_COM_M = (0.0223, 0.002, -0.0005)
MENAGERIE_PRINCIPAL_INERTIA_KGM2 = {
    "trunk": (0.0716565, 0.0630105, 0.0168101),
    "hip": (0.000734064, 0.000468438, 0.000398719),
    "thigh": (0.00478717, 0.00460903, 0.000709268),
    "calf": (0.00149767, 0.00148468, 3.58427e-05),
}
MENAGERIE_HIP_POS_M = (0.1881, 0.04675, 0.0)        # abduction axis from the trunk origin, |x|, |y|
MENAGERIE_THIGH_OFFSET_M = 0.08                     # hip axis outboard of the abduction link
MENAGERIE_THIGH_M = MENAGERIE_CALF_M = 0.213        # hip to knee, knee to foot centre
MENAGERIE_FOOT_RADIUS_M = 0.023
# Per joint of a leg (abduction, hip, knee): range rad, torque limit N m, axis, damping N m s/rad.
MENAGERIE_JOINTS = (
    ("hip_joint", (-0.863, 0.863), 23.7, (1, 0, 0), 1.0),
    ("thigh_joint", (-0.686, 4.501), 23.7, (0, 1, 0), 2.0),
    ("calf_joint", (-2.818, -0.888), 35.55, (0, 1, 0), 2.0),
)
MENAGERIE_ACTUATOR_SUFFIX = ("hip", "thigh", "calf")
MENAGERIE_ARMATURE_KGM2, MENAGERIE_FRICTIONLOSS_NM, MENAGERIE_KP_NM_PER_RAD = 0.01, 0.2, 100.0
MENAGERIE_HOME_LEG_RAD = (0.0, 0.9, -1.8)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(GO1_MJCF))


def test_structure_is_one_floating_trunk_with_twelve_servos(model: mujoco.MjModel) -> None:
    """The MJCF compiles to a free trunk, 12 hinges and 12 position servos, with no floor of its own."""
    assert (model.nq, model.nv, model.nu) == (19, 18, 12)
    trunk = model.body("trunk").id
    assert model.jnt_type[model.body_jntadr[trunk]] == mujoco.mjtJoint.mjJNT_FREE
    assert np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], MENAGERIE_KP_NM_PER_RAD)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -MENAGERIE_KP_NM_PER_RAD)
    assert not np.any(model.geom_bodyid == 0), "the robot file must not carry terrain"
    assert not np.any(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH)


def test_leg_order_and_names_are_the_menageries(model: mujoco.MjModel) -> None:
    """Actuators run FR, FL, RR, RL x (abduction, hip, knee), each on its Menagerie-named joint and body."""
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names == [f"{leg}_{s}" for leg in MENAGERIE_LEGS for s in MENAGERIE_ACTUATOR_SUFFIX]
    for leg in MENAGERIE_LEGS:
        for (joint, *_), suffix, body in zip(MENAGERIE_JOINTS, MENAGERIE_ACTUATOR_SUFFIX, ("hip", "thigh", "calf")):
            j = model.joint(f"{leg}_{joint}").id
            assert model.actuator_trnid[model.actuator(f"{leg}_{suffix}").id, 0] == j
            assert model.jnt_bodyid[j] == model.body(f"{leg}_{body}").id
        assert model.geom(leg).bodyid[0] == model.site(leg).bodyid[0] == model.body(f"{leg}_calf").id


def test_masses_and_inertias(model: mujoco.MjModel) -> None:
    """Total mass within 1 % of 12.74 kg; every body's mass, trunk COM and principal inertias as published."""
    assert model.body_mass.sum() == pytest.approx(MENAGERIE_TOTAL_MASS_KG, rel=0.01)
    trunk = model.body("trunk")
    assert trunk.mass[0] == pytest.approx(MENAGERIE_BODY_MASS_KG["trunk"])
    np.testing.assert_allclose(trunk.ipos, MENAGERIE_TRUNK_COM_M, atol=1e-12)
    np.testing.assert_allclose(trunk.inertia, MENAGERIE_PRINCIPAL_INERTIA_KGM2["trunk"], rtol=1e-9)
    for leg in MENAGERIE_LEGS:
        for part in ("hip", "thigh", "calf"):
            body = model.body(f"{leg}_{part}")
            assert body.mass[0] == pytest.approx(MENAGERIE_BODY_MASS_KG[part]), body.name
            np.testing.assert_allclose(body.inertia, MENAGERIE_PRINCIPAL_INERTIA_KGM2[part], rtol=1e-9,
                                       err_msg=body.name)


def test_link_geometry(model: mujoco.MjModel) -> None:
    """Hips at (+-0.1881, +-0.04675, 0), thigh 0.08 m outboard, knee and foot centre each 0.213 m below."""
    hx, hy, hz = MENAGERIE_HIP_POS_M
    for leg in MENAGERIE_LEGS:
        sx = 1.0 if leg[0] == "F" else -1.0
        sy = 1.0 if leg[1] == "L" else -1.0
        np.testing.assert_allclose(model.body(f"{leg}_hip").pos, (sx * hx, sy * hy, hz), atol=1e-12)
        np.testing.assert_allclose(model.body(f"{leg}_thigh").pos, (0, sy * MENAGERIE_THIGH_OFFSET_M, 0), atol=1e-12)
        np.testing.assert_allclose(model.body(f"{leg}_calf").pos, (0, 0, -MENAGERIE_THIGH_M), atol=1e-12)
        np.testing.assert_allclose(model.site(leg).pos, (0, 0, -MENAGERIE_CALF_M), atol=1e-12)
        np.testing.assert_allclose(model.geom(leg).pos, model.site(leg).pos, atol=1e-12)
        assert model.geom(leg).type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert model.geom(leg).size[0] == pytest.approx(MENAGERIE_FOOT_RADIUS_M)
        assert model.geom(leg).condim[0] >= 3


def test_joint_ranges_axes_and_torque_limits(model: mujoco.MjModel) -> None:
    """Each joint has the published range, axis (+x, +y, +y), damping, armature, friction loss and force range."""
    for leg in MENAGERIE_LEGS:
        for (joint, rng, torque, axis, damping), suffix in zip(MENAGERIE_JOINTS, MENAGERIE_ACTUATOR_SUFFIX):
            j = model.joint(f"{leg}_{joint}")
            np.testing.assert_allclose(j.range, rng, atol=1e-12, err_msg=j.name)
            np.testing.assert_allclose(model.jnt_axis[j.id], axis, atol=1e-12, err_msg=j.name)
            dof = j.dofadr[0]
            assert (model.dof_damping[dof], model.dof_armature[dof], model.dof_frictionloss[dof]) == pytest.approx(
                (damping, MENAGERIE_ARMATURE_KGM2, MENAGERIE_FRICTIONLOSS_NM)), j.name
            act = model.actuator(f"{leg}_{suffix}")
            np.testing.assert_allclose(act.forcerange, (-torque, torque), atol=1e-12, err_msg=act.name)
            np.testing.assert_allclose(act.ctrlrange, rng, atol=1e-12, err_msg=act.name)


def test_home_keyframe_puts_the_feet_on_the_ground(model: mujoco.MjModel) -> None:
    """At `home` every leg is (0, 0.9, -1.8) rad, the trunk level, and the lowest foot point is at z = 0."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qpos[7:], np.tile(MENAGERIE_HOME_LEG_RAD, 4), atol=1e-12)
    np.testing.assert_allclose(data.ctrl, np.tile(MENAGERIE_HOME_LEG_RAD, 4), atol=1e-12)
    feet_z = [data.geom(leg).xpos[2] - MENAGERIE_FOOT_RADIUS_M for leg in MENAGERIE_LEGS]
    np.testing.assert_allclose(feet_z, 0.0, atol=1e-9)


def test_stands_under_its_position_servos(model: mujoco.MjModel) -> None:
    """On a floor at `home`, the servos hold it for 1 s: only the feet touch, it sags under 2 cm and is still."""
    spec = mujoco.MjSpec.from_file(str(GO1_MJCF))
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                            contype=0, conaffinity=1, condim=3, priority=1)
    scene = spec.compile()
    data = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, data, scene.key("home").id)
    mujoco.mj_forward(scene, data)
    trunk = scene.body("trunk").id
    z0 = data.xpos[trunk, 2]
    heights = []
    while data.time < 1.0:
        mujoco.mj_step(scene, data)
        heights.append(data.xpos[trunk, 2])
    heights = np.array(heights)
    # A kp 100 servo yields about 0.05 rad at the knee under a quarter of the weight: 1.2 cm of sag.
    assert np.all(np.abs(heights - z0) < 0.02)
    assert np.ptp(heights[len(heights) // 2:]) < 0.002            # settled: still over the last 0.5 s
    assert data.xmat[trunk].reshape(3, 3)[2, 2] > np.cos(np.radians(1.0))
    assert np.max(np.abs(data.qvel)) < 0.01
    floor = scene.geom("floor").id
    touching = {int(g) for c in data.contact[:data.ncon] for g in (c.geom1, c.geom2) if g != floor}
    assert touching == {scene.geom(leg).id for leg in MENAGERIE_LEGS}
