"""Simulation primitives: scenes, standing, contact forces, Jacobians, inverse dynamics."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2, N_JOINTS
from jumpcli.errors import SimulationError
from jumpcli.robots.params import RobotParams
from jumpcli.robots.description import resolve_robot
from jumpcli.sim.scene import RobotVariant, build_scene_xml, load_model, load_scene
from jumpcli.sim.simulation import Simulation, contact_forces_from_snapshots
from jumpcli.sim.measure import measure_robot
from jumpcli.plan.terrain import GAP_DEPTH_M, Gap, Terrain, TerrainBox

KP_NM_PER_RAD = 60.0
KD_NMS_PER_RAD = 1.5
ALL_FEET = np.ones(4, dtype=bool)
# The default robot's names (the Mini Cheetah's robot file).
FEET, JOINT_NAMES = resolve_robot("mini_cheetah").leg_names, resolve_robot("mini_cheetah").joint_names


@pytest.fixture(scope="module")
def params() -> RobotParams:
    return measure_robot()


def _hold_stand(sim: Simulation, params: RobotParams, duration_s: float) -> None:
    for _ in range(round(duration_s / sim.ctrl_dt_s)):
        sim.step(sim.joint_pd(params.stand_joint_pos_rad, KP_NM_PER_RAD, KD_NMS_PER_RAD))


def _equilibrium_forces(params: RobotParams, sim: Simulation) -> np.ndarray:
    """(4, 3) vertical foot forces, N, that carry the weight with no moment about the COM."""
    state = sim.state()
    rel = state.foot_pos_world_m - state.com_pos_world_m
    rows = np.vstack([np.ones(4), rel[:, 1], rel[:, 0]])
    fz = np.linalg.lstsq(rows, [params.weight_n, 0.0, 0.0], rcond=None)[0]
    forces = np.zeros((4, 3))
    forces[:, 2] = fz
    return forces


def _jt_torques(sim: Simulation, forces: np.ndarray) -> np.ndarray:
    """Leg gravity compensation plus -J^T f for every foot."""
    return sim.gravity_coriolis_torques() - np.einsum("kij,ki->j", sim.foot_jacobians_world(), forces)


def test_time_steps() -> None:
    """Two 1 ms physics steps make one 2 ms control period; other ratios are refused."""
    sim = Simulation()
    assert sim.sim_dt_s == pytest.approx(0.001)
    assert sim.ctrl_dt_s == pytest.approx(CTRL_DT_S)
    assert sim.n_substeps == 2
    with pytest.raises(SimulationError):
        Simulation(ctrl_dt_s=0.0013)


def test_flat_scene_friction_reaches_contacts() -> None:
    """The scene's friction_mu and condim 3 are those of the foot contacts (terrain geoms win)."""
    sim = Simulation(friction_mu=0.45)
    sim.reset_to_stand()
    sim.step(np.zeros(N_JOINTS))
    contacts = sim.data.contact
    assert sim.data.ncon >= 4
    np.testing.assert_allclose(contacts.friction[:sim.data.ncon, 0], 0.45)
    assert np.all(contacts.dim[:sim.data.ncon] == 3)
    assert load_model().ngeom == sim.model.ngeom


def test_stands_under_joint_pd(params: RobotParams) -> None:
    """Joint PD to the stand pose holds the robot upright for 2 s: it settles and does not drift."""
    sim = Simulation()
    start = sim.reset_to_stand()
    _hold_stand(sim, params, 1.0)
    settled = sim.state()
    _hold_stand(sim, params, 1.0)
    end = sim.state()
    assert np.linalg.norm(end.com_pos_world_m - start.com_pos_world_m) < 0.02
    assert np.linalg.norm(end.com_pos_world_m - settled.com_pos_world_m) < 0.001
    assert np.linalg.norm(end.com_vel_world_mps) < 1e-3
    assert end.R_world_body[2, 2] > 0.999
    assert end.foot_contact.all() and not end.trunk_contact
    forces = sim.contact_forces_world()
    assert forces[:, 2].sum() == pytest.approx(params.weight_n, rel=0.01)


def test_state_at_stand_matches_params(params: RobotParams) -> None:
    """At reset the state agrees with the MJCF-derived stand: COM height, feet, level trunk, at rest."""
    sim = Simulation()
    state = sim.reset_to_stand(base_xy=(0.3, -0.2))
    assert state.com_pos_world_m[2] == pytest.approx(params.com_height_stand_m, abs=1e-9)
    np.testing.assert_allclose(state.foot_pos_world_m - state.com_pos_world_m, params.foot_pos_stand_body_m,
                               atol=1e-9)
    np.testing.assert_allclose(state.R_world_body, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(state.joint_pos_rad, params.stand_joint_pos_rad)
    assert not state.com_vel_world_mps.any() and not state.omega_body_radps.any()


def test_jt_torques_produce_commanded_forces(params: RobotParams) -> None:
    """In a static stance, tau = g_legs - J^T f yields ground forces f (within 5 % of the weight share)."""
    sim = Simulation()
    sim.reset_to_stand()
    forces = _equilibrium_forces(params, sim)
    measured = []
    for k in range(250):
        sim.step(_jt_torques(sim, forces))
        if k >= 200:
            measured.append(sim.contact_forces_world())
    error = np.linalg.norm(np.mean(measured, axis=0) - forces, axis=1)
    assert np.all(error < 0.05 * forces[:, 2])
    assert np.linalg.norm(sim.state().com_vel_world_mps) < 0.01


def test_inverse_dynamics_equals_jt_in_static_equilibrium(params: RobotParams) -> None:
    """At rest with forces balancing gravity, inverse dynamics reduces to g_legs - J^T f."""
    sim = Simulation()
    sim.reset_to_stand()
    forces = _equilibrium_forces(params, sim)
    np.testing.assert_allclose(sim.inverse_dynamics_torques(forces, ALL_FEET), _jt_torques(sim, forces),
                               atol=1e-8)


def test_inverse_dynamics_beats_jt_when_accelerating(params: RobotParams) -> None:
    """With forces that accelerate the robot, inverse-dynamics torques deliver them better than J^T f."""
    forces = np.tile([8.0, 0.0, 40.0], (4, 1))          # 1.8 g up, 0.4 g forward
    errors = {}
    for method in ("inverse_dynamics", "jt"):
        sim = Simulation()
        sim.reset_to_stand()
        _hold_stand(sim, params, 0.2)
        measured = []
        for _ in range(10):
            tau = (sim.inverse_dynamics_torques(forces, ALL_FEET) if method == "inverse_dynamics"
                   else _jt_torques(sim, forces))
            sim.step(tau)
            measured.append(sim.contact_forces_world())
        assert sim.state().foot_contact.all()
        errors[method] = np.linalg.norm(np.array(measured) - forces, axis=2).mean()
    assert errors["inverse_dynamics"] < 0.1 * np.linalg.norm(forces[0])
    assert errors["inverse_dynamics"] < 0.7 * errors["jt"]


def test_inverse_dynamics_in_flight_gives_desired_joint_accelerations() -> None:
    """Airborne, the inverse-dynamics torques make MuJoCo's joint accelerations the desired ones."""
    rng = np.random.default_rng(7)
    sim = Simulation(Terrain(gaps=(Gap("pit", -2.0, 2.0),)))
    sim.reset_to_stand(com_height_m=1.0)
    sim.data.qvel[6:] = rng.uniform(-5.0, 5.0, N_JOINTS)
    sim.data.qvel[3:6] = rng.uniform(-2.0, 2.0, 3)
    mujoco.mj_forward(sim.model, sim.data)
    qdd_des = rng.uniform(-300.0, 300.0, N_JOINTS)
    tau = sim.inverse_dynamics_torques(np.zeros((4, 3)), np.zeros(4, dtype=bool), qdd_des)
    # Dry joint friction is outside the inverse dynamics; switch it off to compare exactly.
    sim.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    for name, torque in zip(JOINT_NAMES, tau):
        sim.data.ctrl[sim.model.actuator(name).id] = torque
    mujoco.mj_forward(sim.model, sim.data)
    np.testing.assert_allclose(sim.data.qacc[6:], qdd_des, rtol=1e-6, atol=1e-6)


def _fd_foot_jacobians(sim: Simulation, eps: float = 1e-6) -> np.ndarray:
    """(4, 3, 12) Jacobians of the feet by central finite differences over the 12 joint angles (MuJoCo
    kinematics only): of the point fixed to each shank that is at its foot's contact point now (the
    sphere's bottom), in the world frame, the trunk held."""
    m, d = sim.model, sim.data
    qpos_adr = np.array([m.jnt_qposadr[m.joint(name).id] for name in JOINT_NAMES])
    shanks = [m.body(f"{leg}_shank").id for leg in FEET]
    radius = float(m.geom_size[m.geom(f"{FEET[0]}_foot").id, 0])
    points = np.array([d.geom_xpos[m.geom(f"{leg}_foot").id] - [0.0, 0.0, radius] for leg in FEET])
    local = [d.xmat[b].reshape(3, 3).T @ (p - d.xpos[b]) for b, p in zip(shanks, points)]
    base = d.qpos.copy()
    fd = np.zeros((4, 3, N_JOINTS))
    for j, adr in enumerate(qpos_adr):
        sides = []
        for sign in (1.0, -1.0):
            d.qpos[:] = base
            d.qpos[adr] += sign * eps
            mujoco.mj_kinematics(m, d)
            sides.append(np.array([d.xpos[b] + d.xmat[b].reshape(3, 3) @ q for b, q in zip(shanks, local)]))
        fd[:, :, j] = (sides[0] - sides[1]) / (2 * eps)
    d.qpos[:] = base
    mujoco.mj_forward(m, d)
    return fd


def test_foot_jacobians_match_finite_differences() -> None:
    """foot_jacobians_world() equals finite differences of the feet's contact points over joint angles."""
    rng = np.random.default_rng(3)
    sim = Simulation()
    m, d = sim.model, sim.data
    qpos_adr = np.array([m.jnt_qposadr[m.joint(j).id] for j in range(1, m.njnt)])
    for _ in range(5):
        d.qpos[:3] = rng.uniform(-1.0, 1.0, 3)
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[qpos_adr] = rng.uniform(m.jnt_range[1:, 0], m.jnt_range[1:, 1])
        mujoco.mj_forward(m, d)
        # The Jacobian is of the shank point under the foot at this instant: tracked rigidly.
        np.testing.assert_allclose(sim.foot_jacobians_world(), _fd_foot_jacobians(sim), atol=1e-7)


def test_jacobian_transpose_mapping_gives_bias_minus_jt_f() -> None:
    """tracking's jacobian-transpose mapping gives the legs' bias torques (MuJoCo's qfrc_bias) minus
    sum J_i^T f_i over the stance feet, J_i by finite differences, on seeded random moving configurations,
    forces and stance masks."""
    from jumpcli.run.track import TORQUE_MAPPINGS

    rng = np.random.default_rng(21)
    sim = Simulation()
    m, d = sim.model, sim.data
    qpos_adr = np.array([m.jnt_qposadr[m.joint(name).id] for name in JOINT_NAMES])
    dof_adr = np.array([m.jnt_dofadr[m.joint(name).id] for name in JOINT_NAMES])
    for _ in range(4):
        sim.reset_to_stand(com_height_m=0.3)
        quat = np.array([1.0, 0.0, 0.0, 0.0]) + 0.2 * rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qpos[qpos_adr] += 0.2 * rng.normal(size=N_JOINTS)
        d.qvel[:] = 0.5 * rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        forces = rng.normal(size=(4, 3)) * [10.0, 10.0, 30.0] + [0.0, 0.0, 40.0]
        stance = rng.uniform(size=4) > 0.3
        tau = TORQUE_MAPPINGS["jacobian-transpose"](sim, forces, stance)
        jac = _fd_foot_jacobians(sim)
        expected = d.qfrc_bias[dof_adr] - sum((jac[i].T @ forces[i] for i in range(4) if stance[i]), np.zeros(N_JOINTS))
        np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-6)


def test_com_velocity_is_momentum_over_mass_in_free_fall(params: RobotParams) -> None:
    """Falling while the legs swing, the COM velocity is g t: internal motion leaves momentum alone."""
    sim = Simulation(Terrain(gaps=(Gap("pit", -2.0, 2.0),)))
    sim.reset_to_stand(com_height_m=1.0)
    for k in range(100):
        swing = 0.4 * np.sin(2 * np.pi * 5.0 * k * sim.ctrl_dt_s)
        sim.step(sim.joint_pd(params.stand_joint_pos_rad + swing, 40.0, 1.0))
    state = sim.state()
    np.testing.assert_allclose(state.com_vel_world_mps, [0.0, 0.0, -GRAVITY_MPS2 * state.time_s], atol=1e-3)
    assert not state.foot_contact.any()


def test_gap_scene_has_no_ground_in_the_gap(params: RobotParams) -> None:
    """Over a gap the feet fall through z = 0; beside it the robot stands on the slab at z = 0."""
    terrain = Terrain(gaps=(Gap("gap", -0.5, 0.5),))
    xml = build_scene_xml(terrain, 0.8)
    assert xml.count("ground_slab_") == 2 and f'pos="0 0 {-GAP_DEPTH_M:g}"' in xml
    sim = Simulation(terrain, friction_mu=0.8)
    with pytest.raises(SimulationError):
        sim.reset_to_stand()                              # no ground under any foot
    sim.reset_to_stand(com_height_m=params.com_height_stand_m)
    _hold_stand(sim, params, 0.3)
    falling = sim.state()
    assert np.all(falling.foot_pos_world_m[:, 2] < -0.2)
    assert not falling.foot_contact.any()
    sim.reset_to_stand(base_xy=(-1.0, 0.0))
    _hold_stand(sim, params, 0.5)
    beside = sim.state()
    assert beside.foot_contact.all()
    np.testing.assert_allclose(beside.foot_pos_world_m[:, 2], 0.0, atol=0.003)


def test_platform_scene_supports_the_feet(params: RobotParams) -> None:
    """On a 15 cm platform the robot is placed on its top and stays there, feet at the platform height."""
    top_m = 0.15
    terrain = Terrain(boxes=(TerrainBox("table", "platform", (-0.5, -0.4, 0.0), (0.5, 0.4, top_m)),))
    sim = Simulation(terrain)
    start = sim.reset_to_stand()
    assert start.com_pos_world_m[2] == pytest.approx(top_m + params.com_height_stand_m, abs=1e-9)
    _hold_stand(sim, params, 0.5)
    state = sim.state()
    assert state.foot_contact.all() and not state.trunk_contact
    np.testing.assert_allclose(state.foot_pos_world_m[:, 2], top_m, atol=0.003)
    assert sim.contact_forces_world()[:, 2].sum() == pytest.approx(params.weight_n, rel=0.02)


def test_trunk_contact_is_detected() -> None:
    """Dropped upside down, the trunk touches the ground and trunk_contact reports it."""
    sim = Simulation()
    sim.reset_to_stand(com_height_m=0.3)
    sim.data.qpos[3:7] = (0.0, 1.0, 0.0, 0.0)             # rolled by pi about x
    mujoco.mj_forward(sim.model, sim.data)
    for _ in range(150):
        sim.step(np.zeros(N_JOINTS))
    assert sim.state().trunk_contact


def test_torques_are_clamped_to_motor_limits() -> None:
    """Commands beyond 17 / 17 / 26 N m are clipped to the limit and counted."""
    sim = Simulation()
    sim.reset_to_stand()
    command = np.tile([20.0, -5.0, -30.0], 4)
    assert sim.step(command, n_substeps=1) == 8
    applied = np.array([sim.data.actuator_force[sim.model.actuator(name).id] for name in JOINT_NAMES])
    np.testing.assert_allclose(applied, np.tile([17.0, -5.0, -26.0], 4))


def test_divergence_raises(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A NaN state or torque raises SimulationError instead of continuing silently."""
    monkeypatch.chdir(tmp_path)                           # MuJoCo logs the warning to MUJOCO_LOG.TXT
    sim = Simulation()
    sim.reset_to_stand()
    with pytest.raises(SimulationError):
        sim.step(np.full(N_JOINTS, np.nan))
    sim.data.qvel[0] = np.nan
    with pytest.raises(SimulationError):
        sim.step(np.zeros(N_JOINTS))


def test_load_scene_builds_boxes_with_friction() -> None:
    """Every terrain box becomes a static box geom with the scene's friction."""
    terrain = Terrain(boxes=(TerrainBox("a", "platform", (1.0, -0.5, 0.0), (2.0, 0.5, 0.2)),
                             TerrainBox("b", "hurdle", (0.5, -0.5, 0.0), (0.55, 0.5, 0.14))))
    model = load_scene(terrain, 0.6)
    boxes = [g for g in range(model.ngeom) if model.geom(g).name.startswith("terrain_box_")]
    assert len(boxes) == 2
    for g in boxes:
        assert model.geom_bodyid[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        assert model.geom_friction[g, 0] == pytest.approx(0.6) and model.geom_condim[g] == 3
    hurdle = model.geom("terrain_box_1_b").id
    np.testing.assert_allclose(model.geom_pos[hurdle], [0.525, 0.0, 0.07])
    np.testing.assert_allclose(model.geom_size[hurdle], [0.025, 0.5, 0.07])


# --------------------------------------------------------------------------- fast paths vs references
# The per-tick methods take shortcuts (one pass over plain lists, efc_force read directly, a square
# LU solve, scalar IK, mj_step2 after the class's own forward pass); these compare each with the
# straightforward formulation it replaced.


def _random_contact_states(sim: Simulation, rng: np.random.Generator, n: int):
    """Yield after mj_forward at ``n`` random poses close to the ground: feet, legs and trunk touching in turn."""
    m, d = sim.model, sim.data
    joints = [m.joint(name).id for name in JOINT_NAMES]
    qpos_adr = m.jnt_qposadr[joints]
    for _ in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[:2] = rng.uniform(-1.5, 1.5, 2)
        d.qpos[2] = rng.uniform(0.05, 0.4)
        axis = rng.normal(size=3)
        angle = rng.choice([0.0, rng.uniform(0.0, 0.5), rng.uniform(0.0, np.pi)])
        d.qpos[3:7] = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / np.linalg.norm(axis)])
        d.qpos[qpos_adr] = rng.uniform(m.jnt_range[joints, 0], m.jnt_range[joints, 1])
        d.qvel[:] = rng.normal(size=m.nv)
        d.ctrl[:] = rng.uniform(-10.0, 10.0, m.nu)
        mujoco.mj_forward(m, d)
        yield


def _reference_contacts(sim: Simulation) -> tuple[np.ndarray, bool, np.ndarray]:
    """Foot flags, trunk flag and foot forces the way the loop over d.contact computed them."""
    sim.complete_forward()          # the constraint forces, which step() makes only when asked
    m, d = sim.model, sim.data
    foot_geoms = [m.geom(f"{leg}_foot").id for leg in FEET]
    robot = m.body_rootid[m.geom_bodyid] == m.body("trunk").id
    terrain = m.geom_bodyid == 0
    feet, trunk, forces = np.zeros(4, dtype=bool), False, np.zeros((4, 3))
    wrench = np.zeros(6)
    for i in range(d.ncon):
        if d.contact.efc_address[i] < 0:
            continue
        g1, g2 = (int(g) for g in d.contact.geom[i])
        if terrain[g1] and robot[g2]:
            geom, sign = g2, 1.0
        elif terrain[g2] and robot[g1]:
            geom, sign = g1, -1.0
        else:
            continue
        if geom not in foot_geoms:
            trunk = True
            continue
        k = foot_geoms.index(geom)
        feet[k] = True
        mujoco.mj_contactForce(m, d, i, wrench)
        forces[k] += sign * d.contact.frame[i].reshape(3, 3).T @ wrench[:3]
    return feet, trunk, forces


@pytest.mark.parametrize("cone", ["elliptic", "pyramidal"])
def test_contact_flags_and_forces_equal_the_contact_loop(cone: str) -> None:
    """On random poses over boxes, gaps and flat ground: the flags and foot forces equal the reference loop, and
    the forces made from the poses' snapshots all at once equal contact_forces_world's bit for bit."""
    terrain = Terrain(gaps=(Gap("gap", 0.3, 0.6),),
                      boxes=(TerrainBox("box", "platform", (-1.0, -0.5, 0.0), (-0.2, 0.5, 0.1)),))
    sim = Simulation(terrain)
    if cone == "pyramidal":
        sim.model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    rng = np.random.default_rng(21)
    seen = {"foot": 0, "trunk": 0, "several on a foot": 0}
    snapshots, direct = [], []
    for _ in _random_contact_states(sim, rng, 300):
        feet, trunk, forces = _reference_contacts(sim)
        state = sim.state()
        np.testing.assert_array_equal(state.foot_contact, feet)
        assert state.trunk_contact == trunk
        np.testing.assert_allclose(sim.contact_forces_world(), forces, rtol=1e-12, atol=1e-9)
        snapshots.append(sim.contact_force_snapshot())
        direct.append(sim.contact_forces_world())
        seen["foot"] += feet.any()
        seen["trunk"] += trunk
        found = [c[1] for c in sim._active_terrain_contacts() if c[1] >= 0]
        seen["several on a foot"] += len(found) != len(set(found))
    assert seen["foot"] > 50 and seen["trunk"] > 50, seen
    np.testing.assert_array_equal(contact_forces_from_snapshots(snapshots), np.array(direct))


def _reference_inverse_dynamics(sim: Simulation, forces: np.ndarray, stance: np.ndarray,
                                qdd_des: np.ndarray) -> np.ndarray:
    """The whole-body inverse dynamics stacked row by row and solved by least squares."""
    m, d = sim.model, sim.data
    nv = m.nv
    joint_dofs = np.array([m.jnt_dofadr[m.joint(name).id] for name in JOINT_NAMES])
    feet = sim.state().foot_pos_world_m
    bodies = [m.body(f"{leg}_shank").id for leg in FEET]
    M = np.zeros((nv, nv))
    mujoco.mj_fullM(m, d, M)
    jacs = []
    for k in range(4):
        jac = np.zeros((3, nv))
        mujoco.mj_jac(m, d, jac, None, feet[k], bodies[k])
        jacs.append(jac)
    rhs_dyn = d.qfrc_passive - d.qfrc_bias + sum(jacs[k].T @ forces[k] for k in range(4) if stance[k])
    rows, rhs = [M[:6]], [rhs_dyn[:6]]
    for k in range(4):
        if stance[k]:
            jac_dot = np.zeros((3, nv))
            mujoco.mj_jacDot(m, d, jac_dot, None, feet[k], bodies[k])
            rows.append(jacs[k])
            rhs.append(-jac_dot @ d.qvel)
        else:
            select = np.zeros((3, nv))
            select[np.arange(3), joint_dofs[3 * k:3 * k + 3]] = 1.0
            rows.append(select)
            rhs.append(qdd_des[3 * k:3 * k + 3])
    qdd = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    return (M @ qdd - rhs_dyn)[joint_dofs]


def test_inverse_dynamics_equals_the_least_squares_formulation() -> None:
    """On random states, forces, stance masks and swing accelerations the LU solve equals least squares."""
    sim = Simulation()
    rng = np.random.default_rng(22)
    for _ in _random_contact_states(sim, rng, 60):
        forces = rng.normal(size=(4, 3)) * [10.0, 10.0, 40.0]
        stance = rng.uniform(size=4) > 0.4
        qdd_des = rng.normal(size=N_JOINTS) * 100.0
        tau = sim.inverse_dynamics_torques(forces, stance, qdd_des)
        expected = _reference_inverse_dynamics(sim, forces, stance, qdd_des)
        np.testing.assert_allclose(tau, expected, rtol=1e-7, atol=1e-7)
        # Forces on swing feet are ignored, even non-finite ones.
        forces[~stance] = np.nan
        np.testing.assert_allclose(sim.inverse_dynamics_torques(forces, stance, qdd_des), tau, rtol=1e-12,
                                   atol=1e-10)


@pytest.mark.parametrize("robot", ["mini_cheetah", "go1"])
def test_takeoff_inverse_dynamics_kernel_is_bit_identical_to_the_method(robot: str) -> None:
    """The takeoff's compiled inverse dynamics (MuJoCo's Jacobians and their derivatives, the system and its
    solve in one kernel) gives inverse_dynamics_torques' torques bit for bit, on random states and stance masks;
    its Jacobians are mj_jac's and mj_jacDot's (stance feet) bit for bit."""
    from jumpcli.control import kernels
    from jumpcli.control.takeoff_phase import TORQUE_MAPPINGS

    sim = Simulation(robot=resolve_robot(robot))
    m, d = sim.model, sim.data
    rng = np.random.default_rng(12)
    mapping = TORQUE_MAPPINGS["inverse-dynamics"]
    joints = m.dof_jntid[sim._ids.joint_dof_adr]
    for _ in range(40):
        # A random pose and velocity near the ground (feet, legs and trunk touching in turn).
        qpos = m.qpos0.copy()
        qpos[:3] = [*rng.uniform(-1.5, 1.5, 2), rng.uniform(0.05, 0.4)]
        axis, angle = rng.normal(size=3), rng.choice([0.0, rng.uniform(0.0, 0.5), rng.uniform(0.0, np.pi)])
        qpos[3:7] = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / np.linalg.norm(axis)])
        qpos[sim._ids.joint_qpos_adr] = rng.uniform(m.jnt_range[joints, 0], m.jnt_range[joints, 1])
        sim.set_state(qpos, rng.normal(size=m.nv))
        forces = rng.normal(size=(4, 3)) * [10.0, 10.0, 40.0]
        stance = rng.uniform(size=4) > 0.3
        expected = sim.inverse_dynamics_torques(forces, stance)
        tau = mapping(sim, forces, stance)
        assert np.array_equal(tau, expected)
        # The kernel itself answers (the mapping falls back to the method when it does not: equal, and slow).
        direct = np.empty(12)
        status = kernels.inverse_dynamics_tau_by_legs(*sim.inverse_dynamics_inputs(), np.asarray(forces, dtype=float),
                                                      np.asarray(stance, dtype=bool), direct)
        assert status == kernels.OK
        assert np.array_equal(direct, expected)
        jac, jac_dot = sim.inverse_dynamics_inputs()[-1]
        points = d.geom_xpos[sim._foot_geom] - [0.0, 0.0, sim._ids.foot_radius_m]
        for k, body in enumerate(sim._foot_body):
            ref = np.zeros((3, m.nv))
            mujoco.mj_jac(m, d, ref, None, points[k], body)
            assert np.array_equal(jac[k], ref)
            if stance[k]:
                mujoco.mj_jacDot(m, d, ref, None, points[k], body)
                assert np.array_equal(jac_dot[k], ref)
        # Forces on swing feet are ignored, even non-finite ones.
        forces[~stance] = np.nan
        assert np.array_equal(mapping(sim, forces, stance), expected)


def test_step_reusing_the_forward_pass_is_bit_identical_to_mj_step(params: RobotParams) -> None:
    """step() starts with mj_step2 on its own forward pass and ends with mj_step1, the constraint forces made when
    asked for: the trajectory equals plain mj_step, bit for bit, whether the forces are asked for (even ticks with a
    foot down) or not (the others), and the forces asked for are mj_forward's."""
    sim = Simulation()
    sim.reset_to_stand()
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.time = sim.data.qpos, sim.data.qvel, sim.data.time
    d.qacc_warmstart[:] = sim.data.qacc_warmstart
    rng = np.random.default_rng(23)
    in_contact = 0
    for k in range(300):
        tau = sim.joint_pd(params.stand_joint_pos_rad + 0.15 * np.sin(0.05 * k), 60.0, 1.5) + rng.normal(size=12)
        push = np.array([0.0, 20.0 * np.sin(0.1 * k), 0.0])
        sim.set_trunk_force(push)
        sim.step(tau)
        d.ctrl[:] = np.clip(tau, -sim.torque_limit_nm, sim.torque_limit_nm)   # actuator i drives joint i here
        d.xfrc_applied[sim.trunk_body_id, :3] = push
        for _ in range(sim.n_substeps):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        assert np.array_equal(sim.data.qpos, d.qpos) and np.array_equal(sim.data.qvel, d.qvel), k
        if k % 2 == 0 and sim.state().foot_contact.any():
            sim.contact_forces_world()                    # the acceleration stage step() left out, made now
            assert np.array_equal(sim.data.efc_force, d.efc_force), k
        in_contact += sim.state().foot_contact.any()
    assert in_contact > 200                               # the contact solver was part of it


def test_step_after_outside_changes_takes_full_steps() -> None:
    """qpos changed behind the class's back (no forward pass): step() takes full mj_steps, as plain MuJoCo does."""
    sim = Simulation()
    sim.reset_to_stand()
    m = sim.model
    d = mujoco.MjData(m)
    sim.data.qpos[2] += 0.01
    d.qpos[:], d.qvel[:], d.time = sim.data.qpos, sim.data.qvel, sim.data.time
    d.qacc_warmstart[:] = sim.data.qacc_warmstart
    sim.step(np.zeros(N_JOINTS))
    for _ in range(sim.n_substeps):
        mujoco.mj_step(m, d)
    assert np.array_equal(sim.data.qpos, d.qpos) and np.array_equal(sim.data.qvel, d.qvel)


def _reference_leg_inverse(legs, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vectorised closed-form leg IK (numpy over the four legs, in its canonical angles: abduction about +x,
    hip and knee about -y, knee flexed positive; the MJCF's angles are ``sign`` times them)."""
    p = np.asarray(centres, dtype=float).reshape(4, 3) - legs.abad_pos
    d, l1, l2 = legs.lateral, legs.l1, legs.l2
    r2 = p[:, 1] ** 2 + p[:, 2] ** 2
    z_plane = -np.sqrt(np.maximum(r2 - d * d, 0.0))
    q0 = np.arctan2(p[:, 2], p[:, 1]) - np.arctan2(z_plane, d)
    q0 = (q0 + np.pi) % (2.0 * np.pi) - np.pi
    length = np.hypot(p[:, 0], z_plane)
    length_ok = np.clip(length, np.abs(l1 - l2) + 1e-9, l1 + l2 - 1e-9)
    q2 = np.arccos(np.clip((length_ok ** 2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0))
    q1 = np.arctan2(p[:, 0], -z_plane) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    q = np.stack([q0, q1, q2], axis=-1).reshape(N_JOINTS)
    clipped = np.clip(q, legs.canonical_range[:, 0], legs.canonical_range[:, 1])
    exact = (np.abs(length - length_ok) < 1e-9) & (r2 >= d * d) & np.all((clipped == q).reshape(4, 3), axis=1)
    return clipped * legs.sign, exact


def test_leg_inverse_kinematics_equals_the_vectorised_formula_and_inverts_forward() -> None:
    """Scalar IK equals the numpy formula on targets in and out of reach; reachable ones round-trip."""
    sim = Simulation()
    legs = sim._legs
    rng = np.random.default_rng(24)
    stand = sim.leg_forward_kinematics_body(sim.stand_joint_pos_rad)
    n_exact = n_inexact = 0
    for _ in range(300):
        centres = stand + rng.normal(size=(4, 3)) * rng.choice([0.01, 0.05, 0.2])
        q, exact = sim.leg_inverse_kinematics_body(centres)
        q_ref, exact_ref = _reference_leg_inverse(legs, centres)
        np.testing.assert_allclose(q, q_ref, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(exact, exact_ref)
        np.testing.assert_allclose(sim.leg_forward_kinematics_body(q)[exact], centres[exact], atol=1e-9)
        n_exact += exact.sum()
        n_inexact += (~exact).sum()
    assert n_exact > 100 and n_inexact > 100


@pytest.mark.parametrize("robot", ["mini_cheetah", "go1"])
def test_leg_forward_kinematics_equals_the_vectorised_formula(robot: str) -> None:
    """Forward kinematics (plain floats, leg by leg) gives the numpy formula's numbers (canonical angles, the
    abduction turning (lateral, z) about x): to the ulp (bit for bit where numpy's sin and cos are libm's, as
    on the machine the benchmarks run on), and agrees with MuJoCo's foot geoms."""
    sim = Simulation(robot=resolve_robot(robot))
    legs = sim._legs
    rng = np.random.default_rng(25)
    for _ in range(300):
        q = sim.stand_joint_pos_rad + rng.normal(size=N_JOINTS) * rng.choice([0.05, 0.5, 2.0])
        c = (q * legs.sign).reshape(4, 3)
        x = legs.l1 * np.sin(c[:, 1]) + legs.l2 * np.sin(c[:, 1] + c[:, 2])
        z = -legs.l1 * np.cos(c[:, 1]) - legs.l2 * np.cos(c[:, 1] + c[:, 2])
        cos0, sin0 = np.cos(c[:, 0]), np.sin(c[:, 0])
        expected = legs.abad_pos + np.stack([x, legs.lateral * cos0 - z * sin0, legs.lateral * sin0 + z * cos0], axis=1)
        np.testing.assert_allclose(sim.leg_forward_kinematics_body(q), expected, rtol=0, atol=1e-15)
    state = sim.reset_to_stand()
    R, trunk = state.R_world_body, sim.data.xpos[sim.trunk_body_id]
    centres = (state.foot_pos_world_m + [0.0, 0.0, sim._ids.foot_radius_m] - trunk) @ R
    np.testing.assert_allclose(sim.leg_forward_kinematics_body(state.joint_pos_rad), centres, atol=1e-9)


def test_measured_state_is_read_only_and_independent_of_the_data() -> None:
    """state()'s arrays are read-only copies: stepping on does not change a state taken before."""
    sim = Simulation()
    state = sim.reset_to_stand()
    before = {name: np.array(getattr(state, name)) for name in ("com_pos_world_m", "joint_pos_rad",
                                                                "foot_pos_world_m", "foot_contact")}
    for _ in range(20):
        sim.step(np.full(N_JOINTS, 2.0))
    for name, value in before.items():
        arr = getattr(state, name)
        assert not arr.flags.writeable
        np.testing.assert_array_equal(arr, value)
    with pytest.raises(ValueError):
        state.com_pos_world_m[0] = 1.0


def test_centroidal_angular_velocity_equals_the_composite_inertia_solve() -> None:
    """R^T I_c^-1 L_c by cofactors equals numpy's solve; with the legs locked it is the trunk's own rate."""
    from jumpcli.sim.ids import composite_inertia_world

    for robot in (RobotVariant(), RobotVariant(payload_kg=3.0, mass_scale=1.2)):
        sim = Simulation(Terrain(gaps=(Gap("pit", -3.0, 3.0),)), variant=robot)
        m, d = sim.model, sim.data
        trunk = sim.trunk_body_id
        rng = np.random.default_rng(25)
        for _ in _random_contact_states(sim, rng, 40):
            mujoco.mj_subtreeVel(m, d)
            omega_world = np.linalg.solve(composite_inertia_world(m, d, trunk), d.subtree_angmom[trunk])
            expected = d.xmat[trunk].reshape(3, 3).T @ omega_world
            np.testing.assert_allclose(sim.centroidal_angular_velocity_body(), expected, rtol=1e-10, atol=1e-12)
        d.qvel[6:] = 0.0                                  # a rigid body: every part turns with the trunk
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(sim.centroidal_angular_velocity_body(), d.qvel[3:6], rtol=1e-10, atol=1e-12)


def test_centroidal_angular_velocity_after_state_reads_the_subtree_momenta_state_made() -> None:
    """Right after state() (the tracking tick's order), after_state=True answers bit for bit what the
    call making its own mj_subtreeVel does, along a rollout's steps."""
    sim = Simulation(Terrain())
    sim.reset_to_stand()
    rng = np.random.default_rng(3)
    for _ in range(30):
        sim.step(rng.normal(scale=5.0, size=N_JOINTS))
        sim.state()
        reused = sim.centroidal_angular_velocity_body(after_state=True)
        sim.data.subtree_angmom[:] = np.nan          # the fresh call makes its own
        np.testing.assert_array_equal(reused, sim.centroidal_angular_velocity_body())


def test_terrain_contact_bodies_names_the_non_foot_bodies_touching() -> None:
    """The bodies named are those of the robot's non-foot geoms in a solver contact with the terrain."""
    sim = Simulation(Terrain(boxes=(TerrainBox("box", "platform", (-1.0, -0.5, 0.0), (-0.2, 0.5, 0.1)),)))
    m, d = sim.model, sim.data
    rng = np.random.default_rng(26)
    feet = {m.geom(f"{leg}_foot").id for leg in FEET}
    seen = set()
    for _ in _random_contact_states(sim, rng, 200):
        expected = set()
        for i in range(d.ncon):
            if d.contact.efc_address[i] < 0:
                continue
            g1, g2 = d.contact.geom[i]
            for g, other in ((g1, g2), (g2, g1)):
                body = m.geom_bodyid[g]
                if g not in feet and m.body_rootid[body] == sim.trunk_body_id and m.geom_bodyid[other] == 0:
                    expected.add(m.body(body).name)
        names = sim.terrain_contact_bodies()
        assert names == tuple(sorted(expected))
        assert bool(names) == sim.state().trunk_contact
        seen.update(names)
    assert "trunk" in seen and any(name.endswith("_shank") for name in seen)


PLATFORM = Terrain(boxes=(TerrainBox("p", "platform", (0.4, -1.0, 0.0), (1.2, 1.0, 0.1)),))
HURDLE = Terrain(boxes=(TerrainBox("h", "hurdle", (-0.02, -1.0, 0.0), (0.02, 1.0, 0.26)),))
GAP = Terrain(gaps=(Gap("g", 0.2, 0.6),))


@pytest.mark.parametrize("terrain,base_xy,com_z,expected", [
    (PLATFORM, (0.8, 0.0), None, set()),                                  # standing on its top
    (PLATFORM, (0.22, 0.0), 0.29, {("FR_foot", "the edge of platform 'p'"), ("FL_foot", "the edge of platform 'p'")}),
    (HURDLE, (0.0, 0.0), 0.29, {("trunk", "hurdle 'h'")}),                # the trunk across a hurdle
    (GAP, (0.01, 0.0), 0.29, set()),                                      # front feet on the gap's rim, on top
    (GAP, (0.03, 0.0), 0.25, {("FR_foot", "the wall of gap 'g'"), ("FL_foot", "the wall of gap 'g'")}),
], ids=["platform top", "platform side", "hurdle", "gap rim top", "gap wall"])
def test_obstacle_strikes_name_the_part_and_the_obstacle(terrain: Terrain, base_xy: tuple[float, float],
                                                         com_z: float | None, expected: set) -> None:
    """A box's or the ground's top is support; a hurdle, a platform's side and a gap's wall are strikes,
    each named with the robot part, and the contact point is on the obstacle's face."""
    sim = Simulation(terrain)
    sim.reset_to_stand(com_height_m=com_z, base_xy=base_xy)
    strikes = sim.obstacle_strikes()
    assert {(s.part, s.obstacle) for s in strikes} == expected
    for s in strikes:
        if "platform" in s.obstacle:
            assert s.pos_world_m[0] == pytest.approx(0.4, abs=0.02) and s.pos_world_m[2] < 0.1
        if "gap" in s.obstacle:
            assert s.pos_world_m[0] == pytest.approx(0.2, abs=0.02) and s.pos_world_m[2] < 0.0
    # Flat ground has no obstacle at all.
    flat = Simulation(Terrain())
    flat.reset_to_stand(com_height_m=0.25)
    assert flat.state().foot_contact.all() and flat.obstacle_strikes() == ()


def test_leg_jacobians_are_the_foot_jacobians_own_leg_blocks() -> None:
    """leg_jacobians_world() block k equals foot_jacobians_world()'s foot k, columns of leg k, bit for bit."""
    rng = np.random.default_rng(5)
    sim = Simulation()
    sim.reset_to_stand()
    for _ in range(5):
        sim.step(rng.normal(size=N_JOINTS) * 5.0)
        full = sim.foot_jacobians_world()
        blocks = sim.leg_jacobians_world()
        for k in range(4):
            np.testing.assert_array_equal(blocks[k], full[k][:, 3 * k:3 * k + 3])


def test_foot_forces_joint_torques_equal_the_leg_jacobians_transposed() -> None:
    """foot_forces_joint_torques(f) (MuJoCo's mj_applyFT per foot) equals J^T f leg by leg from
    leg_jacobians_world() (the einsum the landing used) bit for bit, over random poses and forces."""
    rng = np.random.default_rng(6)
    sim = Simulation()
    sim.reset_to_stand()
    for _ in range(20):
        sim.step(rng.normal(size=N_JOINTS) * 5.0)
        f = rng.normal(size=(4, 3)) * 10.0 ** rng.uniform(-2, 3)
        expected = np.einsum("kij,ki->kj", sim.leg_jacobians_world(), f).reshape(N_JOINTS)
        np.testing.assert_array_equal(sim.foot_forces_joint_torques(f), expected)


def test_contacts_found_again_after_the_model_is_edited_in_place() -> None:
    """The per-tick contact list is not reused across a model edit that moves the constraint rows (joint friction
    switched off: no friction-loss rows before the contacts'): forces still equal the reference loop's."""
    sim = Simulation()
    sim.reset_to_stand()
    for _ in range(50):
        sim.step(sim.gravity_coriolis_torques() + sim.joint_pd(sim.stand_joint_pos_rad, 30.0, 1.0))
    feet, _, forces = _reference_contacts(sim)
    assert feet.all()
    np.testing.assert_allclose(sim.contact_forces_world(), forces, rtol=1e-12, atol=1e-9)
    sim.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    mujoco.mj_forward(sim.model, sim.data)
    _, _, forces = _reference_contacts(sim)
    np.testing.assert_allclose(sim.contact_forces_world(), forces, rtol=1e-12, atol=1e-9)
