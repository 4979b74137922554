"""The takeoff's warm-ups change nothing: the VBOC's warm_up before its first tick, the lean leg retraction.

The tracking loop warms the takeoff's first tick in the settle ticks after which it may start (the VBOC's
``warm_up``, the torque mapping) and the plan-end tick's path the tick before it (``TakeoffPhase.after_tick``),
so that those ticks do not run with their code and data out of the caches. Their answers are dropped; the
controller's commands and the retraction's targets must be bit for bit those without them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.constants import N_FEET, N_JOINTS
from jumpcli.control.takeoff import QPSettings, TrackingState, VBOCController
from jumpcli.plan import so3
from jumpcli.plan.motion import bundled_motions, load_motion
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.sim.measure import mini_cheetah


@pytest.fixture(scope="module")
def plan() -> Plan:
    """The bundled backflip on the Mini Cheetah: a full QP weight per sample (P changes every tick) and the legs'
    kinematics (the torque rows change A every tick)."""
    return plan_motion(load_motion(bundled_motions()["backflip"]), mini_cheetah())


def _states(plan: Plan, seed: int) -> list[TrackingState]:
    """Perturbed states along the plan, with joint angles and the trunk's rotation (so with torque rows)."""
    tr = plan.tracking
    rng = np.random.default_rng(seed)
    q_stand = mini_cheetah().stand_joint_pos_rad
    out = []
    for k in range(len(tr.t_s)):
        R = tr.R[k] @ so3.exp(0.1 * rng.normal(size=3))
        out.append(TrackingState(com_pos_world_m=tr.com_pos_m[k] + 0.02 * rng.normal(size=3), R_world_body=R,
                                 com_vel_world_mps=tr.com_vel_mps[k] + 0.2 * rng.normal(size=3),
                                 omega_body_radps=tr.omega_body_radps[k] + rng.normal(size=3),
                                 foot_pos_world_m=tr.feet_m[k] + 0.005 * rng.normal(size=(N_FEET, 3)),
                                 foot_contact=tr.contact[k], joint_pos_rad=q_stand + 0.1 * rng.normal(size=N_JOINTS),
                                 R_world_trunk=R))
    return out


@pytest.mark.parametrize("solver", ["osqp", "daqp", "auto"])
def test_vboc_warm_up_leaves_its_commands_bit_identical(plan: Plan, solver: str) -> None:
    """A VBOC warmed up (on a state far from the plan's) commands, tick by tick, bit for bit what a fresh one does:
    OSQP's workspace is put back as its set-up left it (data, scaling, factorisation, rho, warm start)."""
    tr = plan.tracking
    states = _states(plan, 1)
    settings = QPSettings(solver=solver)
    fresh, warmed = VBOCController(plan, settings=settings), VBOCController(plan, settings=settings)
    assert warmed.torque_rows
    warm_cmd = warmed.warm_up(_states(plan, 2)[0])
    assert np.all(np.isfinite(warm_cmd.forces_world_n))
    warmed.reset()          # the takeoff's start resets it (nothing to do after a warm-up)
    for t, st in zip(tr.t_s, states):
        a, b = fresh.command(float(t), st), warmed.command(float(t), st)
        np.testing.assert_array_equal(a.forces_world_n, b.forces_world_n)
        assert (a.qp_iterations, a.qp_status) == (b.qp_iterations, b.qp_status)


def test_vboc_warm_up_on_a_shared_workspace_leaves_it_alone(plan: Plan) -> None:
    """A VBOC on another's workspace (a replan's) does not warm it: the other's commands are unchanged."""
    tr = plan.tracking
    states = _states(plan, 3)[:20]
    own, reference = VBOCController(plan), VBOCController(plan)
    shared = VBOCController(plan, share_qp_with=own)
    shared.warm_up(states[0])
    for t, st in zip(tr.t_s, states):
        np.testing.assert_array_equal(own.command(float(t), st).forces_world_n,
                                      reference.command(float(t), st).forces_world_n)


def _retract_formula(legs, q: np.ndarray, length_m: float) -> np.ndarray:
    """LegGeometry.retract's formula as first written (numpy, one call per operation)."""
    q = (np.asarray(q, dtype=float).reshape(N_JOINTS) * legs.sign).reshape(N_FEET, 3)
    l1, l2 = legs.l1, legs.l2
    x = l1 * np.sin(q[:, 1]) + l2 * np.sin(q[:, 1] + q[:, 2])
    z = -l1 * np.cos(q[:, 1]) - l2 * np.cos(q[:, 1] + q[:, 2])
    length = np.minimum(np.hypot(x, z), max(float(length_m), float(np.max(np.abs(l1 - l2))) + 1e-6))
    q2 = legs.knee_branch * np.arccos(np.clip((length ** 2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0))
    q1 = np.arctan2(x, -z) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    out = np.stack([q[:, 0], q1, q2], axis=-1).reshape(N_JOINTS)
    return np.clip(out, legs.canonical_range[:, 0], legs.canonical_range[:, 1]) * legs.sign


def test_leg_retraction_is_its_formula_bit_for_bit() -> None:
    """The retraction with fewer numpy calls gives the formula's numbers exactly (random poses, lengths from
    below the shortest leg to beyond the longest, angles past the joint ranges)."""
    robot = mini_cheetah()
    legs = robot.legs
    rng = np.random.default_rng(0)
    for _ in range(2000):
        q = robot.stand_joint_pos_rad + rng.normal(size=N_JOINTS) * 0.8
        length = float(rng.uniform(0.0, 0.5))
        np.testing.assert_array_equal(legs.retract(q, length), _retract_formula(legs, q, length))
    assert math.isnan(legs.retract(np.full(N_JOINTS, np.nan), 0.2)[1])
