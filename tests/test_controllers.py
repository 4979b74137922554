"""jumpcli.control.takeoff: open-loop interpolation, the VBOC QP's constraints, optimality and fallback."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from jumpcli.plan import so3
from jumpcli.constants import N_FEET
from jumpcli.control.takeoff import _project_onto_U as closed_form_projection
from jumpcli.control.takeoff import (
    Controller,
    ForceCommand,
    OpenLoopController,
    QPSettings,
    TrackingState,
    VBOCController,
    _WrapperCalls,
    time_ticks,
)
from jumpcli.plan.linearize import N_STATE, error_state
from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.robots.params import RobotParams

# Tolerances of the constraint checks [N]: the command is clipped into U, so only rounding remains.
CONSTRAINT_TOL_N = 1e-9
# The VBOC's ways of solving its QP: closed form (for H = c I, without the torque rows), OSQP (the default), DAQP.
SOLVERS = ("auto", "osqp", "daqp")
OSQP = QPSettings(solver="osqp")


def _robot() -> RobotParams:
    """A Mini-Cheetah-like SRB built by hand, so these tests do not need the MJCF (its shank sized so that the
    planner's reach is 0.32 m)."""
    hips = np.array([[0.19, -0.111, 0.0], [0.19, 0.111, 0.0], [-0.19, -0.111, 0.0], [-0.19, 0.111, 0.0]])
    feet = hips.copy()
    feet[:, 2] = -0.30
    return RobotParams(name="hand_built", mjcf_sha256="", leg_names=("FR", "FL", "HR", "HL"),
                       joint_names=tuple(f"{leg}_{j}" for leg in ("FR", "FL", "HR", "HL") for j in ("abad", "hip", "knee")),
                       mass_kg=8.912, inertia_body_kgm2=np.diag([0.074, 0.258, 0.298]), com_in_trunk_m=np.zeros(3),
                       hip_pos_body_m=hips, foot_pos_stand_body_m=feet, com_height_stand_m=0.30,
                       hip_height_stand_m=0.30, thigh_length_m=np.full(4, 0.209), shank_length_m=np.full(4, 0.19285),
                       knee_lateral_m=np.full(4, 0.004), foot_radius_m=0.019,
                       torque_limit_nm=np.tile([17.0, 17.0, 26.0], 4),
                       joint_range_rad=np.tile([[-1.5, 1.5], [-2.6, 2.6], [0.3, 2.7]], (4, 1)),
                       stand_joint_pos_rad=np.tile([0.0, -0.8, 1.6], 4), leg_inertia_kgm2=np.full(4, 0.0079),
                       stand_leg_length_m=np.full(4, 0.30), force_bound_n=np.full(4, 186.0),
                       force_bound_crouch_n=np.full(4, 153.0))


@pytest.fixture(scope="module")
def plan() -> Plan:
    """A forward jump with the paper's continuous Riccati: the QP weight is R = r I, so the closed form applies."""
    return plan_motion(motion_from_text("name: fwd\nlanding: {target: [0.5, 0]}"), _robot(), riccati="continuous")


@pytest.fixture(scope="module")
def plan_discrete() -> Plan:
    """The same jump with the default, discrete Riccati: a full QP weight H_k = R dt + B_d^T P B_d per sample."""
    return plan_motion(motion_from_text("name: fwd\nlanding: {target: [0.5, 0]}"), _robot())


@pytest.fixture(scope="module")
def plan_with_swing(plan: Plan) -> Plan:
    """The same plan with the front-right foot lifted over the middle third of the takeoff (planned swing)."""
    return _with_swing(plan)


def _with_swing(plan: Plan) -> Plan:
    tr = plan.tracking
    m = len(tr.t_s)
    contact = tr.contact.copy()
    contact[m // 3: 2 * m // 3, 0] = False
    forces = np.where(contact[:, :, None], tr.forces_n, 0.0)
    return dataclasses.replace(plan, tracking=dataclasses.replace(tr, contact=contact, forces_n=forces))


def _random_error_state(rng: np.random.Generator, scale: float) -> np.ndarray:
    """s with 1-sigma errors of scale * (2 cm, 0.1 rad, 0.2 m/s, 1 rad/s, 5 mm per foot)."""
    sigma = np.concatenate([np.full(3, 0.02), np.full(3, 0.1), np.full(3, 0.2), np.full(3, 1.0), np.full(12, 0.005)])
    return scale * sigma * rng.normal(size=N_STATE)


def _check_in_U(ctrl: VBOCController, k: int, f: np.ndarray, stance: np.ndarray,
                tol_n: float = CONSTRAINT_TOL_N) -> None:
    f_d = ctrl.tracking.forces_n[k]
    mu, band, f_max = ctrl.mu, ctrl.normal_band_n, ctrl.f_max_n
    for i in range(N_FEET):
        if not stance[i]:
            np.testing.assert_allclose(f[i], 0.0, rtol=0, atol=tol_n if tol_n > CONSTRAINT_TOL_N else 0.0)
            continue
        fx, fy, fz = f[i]
        assert abs(fx) <= mu * fz + tol_n
        assert abs(fy) <= mu * fz + tol_n
        hi = min(f_max, f_d[i, 2] + band)
        lo = min(max(ctrl.f_z_min_n, f_d[i, 2] - band), hi)
        assert lo - tol_n <= fz <= hi + tol_n


def _project_onto_polytope(p: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Euclidean projection of ``p`` (3,) onto ``{f: A f <= b}`` by enumerating active sets of up to 3 rows
    (the nearest feasible point of each face's affine hull); None when the set is empty."""
    best, best_d = None, np.inf
    for n_active in range(4):
        for S in itertools.combinations(range(len(b)), n_active):
            A_S = A[list(S)]
            G = A_S @ A_S.T
            if n_active and np.linalg.matrix_rank(G) < n_active:
                continue
            f = p - A_S.T @ np.linalg.solve(G, A_S @ p - b[list(S)]) if n_active else p.copy()
            if np.all(A @ f <= b + 1e-9) and np.linalg.norm(f - p) < best_d:
                best, best_d = f, np.linalg.norm(f - p)
    return best


def _project_onto_U(p: np.ndarray, mu: float, lo: float, hi: float) -> np.ndarray:
    """Euclidean projection of a force (3,) onto {|f_x|, |f_y| <= mu f_z, lo <= f_z <= hi}, enumerating active sets."""
    A = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu],
                  [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    best = _project_onto_polytope(p, A, np.array([0.0, 0.0, 0.0, 0.0, hi, -lo]))
    assert best is not None
    return best


def _reference_qp(ctrl: VBOCController, k: int, s: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """The QP in closed form for H = r I: per stance foot, the LQR force projected onto U; zero in swing."""
    tr = ctrl.tracking
    H = tr.qp_H[k]
    assert np.allclose(H, H[0, 0] * np.eye(12))  # the continuous plan's R is a multiple of I; the QP splits per foot
    f_lqr = tr.forces_n[k] - (np.linalg.solve(H, tr.B[k].T @ tr.P[k] @ s)).reshape(N_FEET, 3)
    out = np.zeros((N_FEET, 3))
    for i in np.flatnonzero(stance):
        f_dz = tr.forces_n[k, i, 2]
        hi = min(ctrl.f_max_n, f_dz + ctrl.normal_band_n)
        lo = min(max(ctrl.f_z_min_n, f_dz - ctrl.normal_band_n), hi)
        out[i] = _project_onto_U(f_lqr[i], ctrl.mu, lo, hi)
    return out


def _perturbed(tr, k: int, rng: np.random.Generator, contact: np.ndarray | None = None) -> TrackingState:
    return TrackingState(com_pos_world_m=tr.com_pos_m[k] + 0.03 * rng.normal(size=3),
                         R_world_body=tr.R[k] @ so3.exp(0.2 * rng.normal(size=3)),
                         com_vel_world_mps=tr.com_vel_mps[k] + 0.3 * rng.normal(size=3),
                         omega_body_radps=tr.omega_body_radps[k] + 2.0 * rng.normal(size=3),
                         foot_pos_world_m=tr.feet_m[k] + 0.01 * rng.normal(size=(N_FEET, 3)),
                         foot_contact=tr.contact[k] if contact is None else contact)


def test_controllers_implement_the_protocol(plan: Plan) -> None:
    """Both controllers are Controllers with distinct names and return ForceCommands of the right shapes."""
    ctrls = [OpenLoopController(plan), VBOCController(plan)]
    assert all(isinstance(c, Controller) for c in ctrls)
    assert len({c.name for c in ctrls}) == 2
    st = TrackingState.from_plan(plan.tracking, 10)
    for c in ctrls:
        c.reset()
        cmd = c.command(float(plan.tracking.t_s[10]), st)
        assert isinstance(cmd, ForceCommand)
        assert cmd.forces_world_n.shape == cmd.planned_forces_world_n.shape == (N_FEET, 3)
        assert cmd.error_state.shape == (N_STATE,)


def test_tracking_state_rejects_wrong_shapes(plan: Plan) -> None:
    """TrackingState names the field whose shape is wrong."""
    st = TrackingState.from_plan(plan.tracking, 0)
    with pytest.raises(ValueError, match="foot_pos_world_m"):
        dataclasses.replace(st, foot_pos_world_m=np.zeros((3, 3)))


def test_open_loop_returns_planned_forces_at_knots(plan: Plan) -> None:
    """At every sample time the open-loop command is the plan's force, zero for feet not in planned contact."""
    tr = plan.tracking
    ctrl = OpenLoopController(plan)
    for k, t in enumerate(tr.t_s):
        cmd = ctrl.command(float(t), TrackingState.from_plan(tr, k))
        np.testing.assert_allclose(cmd.forces_world_n, np.where(tr.contact[k][:, None], tr.forces_n[k], 0.0),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(cmd.error_state, 0.0, atol=1e-12)
        assert not cmd.qp_failed and cmd.qp_iterations == 0


def test_open_loop_interpolates_linearly_and_holds_ends(plan_with_swing: Plan) -> None:
    """Between samples the force is the linear blend (held if the foot lifts next, zero if lifted); ends are held."""
    tr = plan_with_swing.tracking
    ctrl = OpenLoopController(plan_with_swing)
    dt = tr.ctrl_dt_s
    rng = np.random.default_rng(3)
    for k in range(len(tr.t_s) - 1):
        w = float(rng.uniform(0.05, 0.95))
        f = ctrl.planned_forces((k + w) * dt)
        c0, c1 = tr.contact[k], tr.contact[k + 1]
        for i in range(N_FEET):
            if c0[i] and c1[i]:
                expected = (1 - w) * tr.forces_n[k, i] + w * tr.forces_n[k + 1, i]
            elif c0[i]:
                expected = tr.forces_n[k, i]
            else:
                expected = np.zeros(3)
            np.testing.assert_allclose(f[i], expected, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ctrl.planned_forces(tr.t_s[-1] + 0.1), ctrl.planned_forces(tr.t_s[-1]))
    np.testing.assert_array_equal(ctrl.planned_forces(-0.01), ctrl.planned_forces(0.0))


@pytest.mark.parametrize("solver", SOLVERS)
def test_vboc_on_the_plan_returns_planned_forces(plan: Plan, solver: str) -> None:
    """With the robot exactly on the plan (s = 0) the VBOC commands the planned forces at every sample."""
    tr = plan.tracking
    ctrl = VBOCController(plan, settings=QPSettings(solver=solver))
    for k, t in enumerate(tr.t_s):
        cmd = ctrl.command(float(t), TrackingState.from_plan(tr, k))
        assert not cmd.qp_failed, cmd.qp_status
        np.testing.assert_allclose(cmd.error_state, 0.0, atol=1e-12)
        np.testing.assert_allclose(cmd.forces_world_n, tr.forces_n[k], rtol=0, atol=1e-4)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vboc_answer_satisfies_its_constraints(plan_with_swing: Plan, seed: int, solver: str) -> None:
    """For random large errors and measured contacts: forces in the friction pyramid and f_z band, zero in swing."""
    tr = plan_with_swing.tracking
    ctrl = VBOCController(plan_with_swing, settings=QPSettings(solver=solver))
    rng = np.random.default_rng(seed)
    n_active = 0
    for _ in range(60):
        k = int(rng.integers(len(tr.t_s)))
        measured = rng.uniform(size=N_FEET) > 0.2
        s = _random_error_state(rng, scale=float(rng.choice([1.0, 5.0, 20.0])))
        stance = tr.contact[k] & measured
        cmd = ctrl.command_error_state(k, s, stance)
        assert not cmd.qp_failed, cmd.qp_status
        _check_in_U(ctrl, k, cmd.forces_world_n, stance)
        lqr = np.where(stance[:, None], tr.forces_n[k] + ctrl.lqr_du(float(tr.t_s[k]), s).reshape(N_FEET, 3), 0.0)
        n_active += not np.allclose(cmd.forces_world_n, lqr, atol=1e-2)
    assert n_active > 10  # the draws do exercise the constraints


@pytest.mark.parametrize("solver", SOLVERS)
def test_vboc_command_zeroes_feet_out_of_contact(plan_with_swing: Plan, solver: str) -> None:
    """Through command(): feet in planned swing or measured off the ground get exactly zero force."""
    tr = plan_with_swing.tracking
    ctrl = VBOCController(plan_with_swing, settings=QPSettings(solver=solver))
    rng = np.random.default_rng(7)
    for k in range(0, len(tr.t_s), 3):
        measured = rng.uniform(size=N_FEET) > 0.3
        cmd = ctrl.command(float(tr.t_s[k]), _perturbed(tr, k, rng, contact=measured))
        assert not cmd.qp_failed, cmd.qp_status
        _check_in_U(ctrl, k, cmd.forces_world_n, tr.contact[k] & measured)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", [0, 1])
def test_vboc_matches_a_reference_qp_solver(plan_with_swing: Plan, seed: int, solver: str) -> None:
    """With constraints active, the VBOC's answer equals the LQR force projected onto U: to OSQP's tolerance
    with OSQP, to rounding in closed form."""
    tr = plan_with_swing.tracking
    ctrl = VBOCController(plan_with_swing, settings=QPSettings(solver=solver))
    assert ctrl.closed_form == (solver == "auto")
    rtol, atol = (5e-5, 1e-3) if solver == "osqp" else (1e-9, 1e-9)
    rng = np.random.default_rng(seed)
    for _ in range(15):
        k = int(rng.integers(len(tr.t_s)))
        stance = tr.contact[k] & (rng.uniform(size=N_FEET) > 0.2)
        s = _random_error_state(rng, scale=5.0)
        cmd = ctrl.command_error_state(k, s, stance)
        np.testing.assert_allclose(cmd.forces_world_n, _reference_qp(ctrl, k, s, stance), rtol=rtol, atol=atol)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vboc_equals_lqr_law_when_unconstrained(plan: Plan, seed: int, solver: str) -> None:
    """With a small error and no normal-force band, du = -R^-1 B^T P s to 1e-4 relative."""
    tr = plan.tracking
    ctrl = VBOCController(plan, normal_band_n=math.inf, settings=QPSettings(solver=solver))
    rng = np.random.default_rng(seed)
    # Samples where every planned normal force is well inside (0, f_max), so nothing is active.
    ok = np.flatnonzero(np.all((tr.forces_n[:, :, 2] > 15.0) & (tr.forces_n[:, :, 2] < ctrl.f_max_n - 15.0), axis=1)
                        & np.all(tr.contact, axis=1))
    assert len(ok) > 10
    for k in rng.choice(ok, size=10, replace=False):
        s = _random_error_state(rng, scale=0.2)
        # Scaled down until the LQR force is well inside the friction pyramid (nothing active).
        f_d = tr.forces_n[k]
        du_full = (-np.linalg.solve(tr.R_weight, tr.B[k].T @ tr.P[k] @ s)).reshape(N_FEET, 3)
        room = ctrl.mu * f_d[:, 2] - np.abs(f_d[:, :2]).max(axis=1)           # pyramid slack at du = 0, N
        need = np.abs(du_full[:, :2]).max(axis=1) + ctrl.mu * np.abs(du_full[:, 2])
        s = s * min(1.0, 0.5 * float(np.min(room / np.maximum(need, 1e-12))))
        t = float(tr.t_s[k])
        du_lqr = -np.linalg.solve(tr.R_weight, tr.B[k].T @ tr.P[k] @ s)   # the paper's LQR law
        np.testing.assert_allclose(ctrl.lqr_du(t, s), du_lqr, rtol=1e-10, atol=1e-10)
        cmd = ctrl.command_error_state(int(k), s, tr.contact[k])
        du = (cmd.forces_world_n - tr.forces_n[k]).reshape(-1)
        assert np.abs(du_lqr).max() > 0.05  # a non-trivial correction
        assert np.linalg.norm(du - du_lqr) <= 1e-4 * np.linalg.norm(du_lqr)


def test_vboc_holds_the_last_sample_after_the_plan(plan: Plan) -> None:
    """After liftoff time T the VBOC uses the last plan sample."""
    tr = plan.tracking
    ctrl = VBOCController(plan)
    st = _perturbed(tr, len(tr.t_s) - 1, np.random.default_rng(0))
    a = ctrl.command(float(tr.t_s[-1]), st)
    ctrl.reset()
    b = ctrl.command(float(tr.t_s[-1]) + 0.05, st)
    np.testing.assert_array_equal(a.error_state, b.error_state)
    np.testing.assert_allclose(a.forces_world_n, b.forces_world_n, atol=1e-9)


@pytest.mark.parametrize("solver", SOLVERS)
def test_vboc_is_reproducible_after_reset(plan: Plan, solver: str) -> None:
    """The same tick sequence after reset() gives bit-identical commands (warm starts do not leak)."""
    tr = plan.tracking
    ctrl = VBOCController(plan, settings=QPSettings(solver=solver))
    rng = np.random.default_rng(4)
    states = [_perturbed(tr, k, rng) for k in range(len(tr.t_s))]

    def run() -> np.ndarray:
        ctrl.reset()
        return np.array([ctrl.command(float(t), st).forces_world_n for t, st in zip(tr.t_s, states)])

    np.testing.assert_array_equal(run(), run())


def test_vboc_falls_back_to_the_plan_when_osqp_fails(plan: Plan) -> None:
    """With max_iter = 1 OSQP cannot converge: the tick reports qp_failed and commands the planned forces."""
    tr = plan.tracking
    ctrl = VBOCController(plan, settings=QPSettings(max_iter=1, solver="osqp"))
    rng = np.random.default_rng(5)
    k = len(tr.t_s) // 2
    measured = np.array([True, True, False, True])
    cmd = ctrl.command(float(tr.t_s[k]), _perturbed(tr, k, rng, contact=measured))
    assert cmd.qp_failed
    assert cmd.qp_status not in ("solved", "solved inaccurate")
    np.testing.assert_array_equal(cmd.forces_world_n, np.where(measured[:, None], tr.forces_n[k], 0.0))
    np.testing.assert_array_equal(cmd.planned_forces_world_n, tr.forces_n[k])


@pytest.mark.parametrize("solver", SOLVERS)
def test_vboc_falls_back_on_a_nonfinite_state(plan: Plan, solver: str) -> None:
    """A NaN in the measured state gives the planned forces and qp_failed, and the next good tick solves again."""
    tr = plan.tracking
    ctrl = VBOCController(plan, settings=QPSettings(solver=solver))
    k = 20
    good = TrackingState.from_plan(tr, k)
    bad = dataclasses.replace(good, com_vel_world_mps=np.array([np.nan, 0.0, 0.0]))
    cmd = ctrl.command(float(tr.t_s[k]), bad)
    assert cmd.qp_failed
    np.testing.assert_array_equal(cmd.forces_world_n, tr.forces_n[k])
    assert not ctrl.command(float(tr.t_s[k]), good).qp_failed


def test_time_ticks_reports_finite_timings(plan: Plan) -> None:
    """The micro-benchmark runs and reports finite numbers (no assertion on their size)."""
    for ctrl in (OpenLoopController(plan), VBOCController(plan), VBOCController(plan, settings=OSQP)):
        timing = time_ticks(ctrl, 50)
        assert timing.n == 50 and timing.failures == 0
        assert np.isfinite([timing.median_us, timing.p99_us, timing.max_us]).all()


def test_vboc_error_state_is_the_linearize_one(plan: Plan) -> None:
    """command()'s error state (precomputed plan part, compiled: jumpcli.control.kernels.vboc_qp_data) equals
    linearize.error_state to rounding: the same formula, but the compiled R_d^T R and libm's atan2 round on their
    own (numpy's 3 x 3 product and its SIMD arctan2 differ from them in the last bit in most and some cases)."""
    tr = plan.tracking
    ctrl = VBOCController(plan)
    rng = np.random.default_rng(8)
    for k in range(0, len(tr.t_s), 5):
        st = _perturbed(tr, k, rng)
        cmd = ctrl.command(float(tr.t_s[k]), st)
        expected = error_state(st.com_pos_world_m, st.R_world_body, st.com_vel_world_mps, st.omega_body_radps,
                               st.foot_pos_world_m, tr.com_pos_m[k], tr.R[k], tr.com_vel_mps[k],
                               tr.omega_body_radps[k], tr.feet_m[k])
        np.testing.assert_allclose(cmd.error_state, expected, rtol=1e-13, atol=1e-15)


def test_vboc_clipping_equals_numpy_clip(plan_with_swing: Plan) -> None:
    """The compiled clip into U equals the np.clip formula to the bit, swing feet zero."""
    tr = plan_with_swing.tracking
    ctrl = VBOCController(plan_with_swing, settings=OSQP)
    rng = np.random.default_rng(9)
    for _ in range(200):
        k = int(rng.integers(len(tr.t_s)))
        stance = tr.contact[k] & (rng.uniform(size=N_FEET) > 0.2)
        du = rng.normal(size=12) * rng.choice([1e-6, 10.0, 200.0])
        f = tr.forces_n[k] + du.reshape(N_FEET, 3)
        fz = np.clip(f[:, 2], ctrl._lo_z[k], ctrl._hi_z[k])
        lim = ctrl.mu * fz
        expected = np.stack([np.clip(f[:, 0], -lim, lim), np.clip(f[:, 1], -lim, lim), fz], axis=-1)
        expected = np.where(stance[:, None], expected, 0.0)
        np.testing.assert_array_equal(ctrl._clip(k, du, stance), expected)


def test_vboc_extension_calls_equal_the_osqp_wrapper(plan_with_swing: Plan) -> None:
    """Talking to OSQP's extension object gives bit-identical commands to going through osqp.OSQP, with the
    legs' torque rows (whose matrix values change every tick) on every other tick."""
    tr = plan_with_swing.tracking
    fast, slow = VBOCController(plan_with_swing, settings=OSQP), VBOCController(plan_with_swing, settings=OSQP)
    assert not isinstance(fast._osqp, _WrapperCalls)
    slow._osqp = _WrapperCalls(slow._solver)
    rng = np.random.default_rng(10)
    for ctrl in (fast, slow):
        ctrl.reset()
    for k in range(len(tr.t_s)):
        st = _perturbed(tr, k, rng, contact=rng.uniform(size=N_FEET) > 0.2)
        if k % 2:
            st = dataclasses.replace(st, joint_pos_rad=np.tile([0.0, -0.8, 1.6], N_FEET) + 0.2 * rng.normal(size=12),
                                     R_world_trunk=st.R_world_body)
        a, b = fast.command(float(tr.t_s[k]), st), slow.command(float(tr.t_s[k]), st)
        np.testing.assert_array_equal(a.forces_world_n, b.forces_world_n)
        assert (a.qp_status, a.qp_iterations, a.qp_failed) == (b.qp_status, b.qp_iterations, b.qp_failed)


def _bare_osqp_stdout(capfd: pytest.CaptureFixture[str]) -> str:
    """What OSQP itself prints to stdout, whatever its wording, solving with polishing and no active constraint."""
    import osqp
    import scipy.sparse as sparse

    solver = osqp.OSQP()
    solver.setup(sparse.csc_matrix(np.eye(2)), np.array([1.0, -1.0]), sparse.csc_matrix(np.eye(2)),
                 np.full(2, -10.0), np.full(2, 10.0), polishing=True, verbose=False)
    solver.solve(raise_error=False)
    out, _ = capfd.readouterr()
    return out


def test_vboc_never_writes_to_stdout(plan: Plan, capfd: pytest.CaptureFixture[str]) -> None:
    """OSQP's own output (polishing notices, failures) goes to stderr: stdout stays empty, as the CLI needs."""
    printed = _bare_osqp_stdout(capfd)
    if not printed.strip():
        pytest.skip("this osqp prints nothing on a polished solve: nothing to redirect")
    tr = plan.tracking
    # Polishing on a tick with no active constraint makes OSQP print (osqp 1.1.3: "Polishing not needed"); such a
    # tick reaches OSQP only without the unconstrained answer first.
    for settings in (QPSettings(polishing=True, solver="osqp", unconstrained_first=False),
                     QPSettings(max_iter=1, solver="osqp"), OSQP,
                     QPSettings()):
        ctrl = VBOCController(plan, settings=settings, normal_band_n=math.inf)
        rng = np.random.default_rng(11)
        for k in range(0, len(tr.t_s), 10):
            ctrl.command(float(tr.t_s[k]), TrackingState.from_plan(tr, k))
            ctrl.command(float(tr.t_s[k]), _perturbed(tr, k, rng))
        bad = dataclasses.replace(TrackingState.from_plan(tr, 0), com_vel_world_mps=np.array([np.nan, 0.0, 0.0]))
        assert ctrl.command(0.0, bad).qp_failed
        ctrl.reset()
    out, err = capfd.readouterr()
    assert out == ""
    # The test does exercise OSQP's printing: what the bare solver printed, in its own words, went to stderr.
    assert printed.strip().splitlines()[0] in err


def test_projection_onto_U_is_the_nearest_point() -> None:
    """The closed-form projection equals the one by active-set enumeration, on points all around the pyramid."""
    rng = np.random.default_rng(12)
    for _ in range(150):
        mu = float(rng.choice([0.0, 0.3, 0.6, 1.0, 1.5]))
        lo, hi = sorted(float(x) for x in rng.choice([0.0, 5.0, 20.0, 60.0], size=2))
        if rng.uniform() < 0.1:
            lo = hi                                         # a band of width zero
        p = rng.normal(size=3) * rng.choice([1.0, 10.0, 50.0]) + [0.0, 0.0, float(rng.uniform(-10.0, 80.0))]
        got = np.array(closed_form_projection(float(p[0]), float(p[1]), float(p[2]), mu, lo, hi))
        np.testing.assert_allclose(got, _project_onto_U(p, mu, lo, hi), rtol=0, atol=1e-9)
        assert abs(got[0]) <= mu * got[2] and abs(got[1]) <= mu * got[2] and lo <= got[2] <= hi


def test_vboc_closed_form_equals_osqp_along_a_rollout_like_sequence(plan_with_swing: Plan) -> None:
    """On perturbed states along the plan the closed form and OSQP agree to OSQP's tolerance."""
    tr = plan_with_swing.tracking
    exact = VBOCController(plan_with_swing, settings=QPSettings(solver="auto"))
    iterative = VBOCController(plan_with_swing)           # the default: OSQP, as in the paper
    assert exact.closed_form and not iterative.closed_form
    rng = np.random.default_rng(13)
    for k in range(len(tr.t_s)):
        st = _perturbed(tr, k, rng, contact=rng.uniform(size=N_FEET) > 0.1)
        a, b = exact.command(float(tr.t_s[k]), st), iterative.command(float(tr.t_s[k]), st)
        assert a.qp_status == "solved" and a.qp_iterations == 0 and not a.qp_failed
        np.testing.assert_array_equal(a.error_state, b.error_state)
        # OSQP stops once its residuals are below eps_abs + eps_rel * (the largest force, N); its solution is
        # within a few times that (the scaled QP's conditioning): allow five times.
        qs = iterative.settings
        tol = 5.0 * (qs.eps_abs + qs.eps_rel * float(np.abs(a.forces_world_n).max()))
        np.testing.assert_allclose(a.forces_world_n, b.forces_world_n, rtol=0.0, atol=max(tol, 1e-3))


def _with_joint_angles(st: TrackingState, rng: np.random.Generator) -> TrackingState:
    """``st`` with joint angles about the stand's and the trunk's rotation: the QP gets its joint-torque rows."""
    return dataclasses.replace(st, joint_pos_rad=np.tile([0.0, -0.8, 1.6], N_FEET) + 0.25 * rng.normal(size=12),
                               R_world_trunk=st.R_world_body)


@pytest.mark.parametrize("riccati", ["continuous", "discrete"])
def test_vboc_daqp_solves_the_qp_with_its_torque_rows_exactly(request: pytest.FixtureRequest, riccati: str) -> None:
    """DAQP solves the whole QP, the legs' joint-torque rows included (which the closed form leaves out): its
    commands equal OSQP's run to eps 1e-10 to that tolerance, on perturbed states with joint angles, both
    Riccati methods' QPs; and, for the continuous plan's H = r I, where the QP splits per foot into the
    projection of the LQR force onto U and the torque rows, the projection by active-set enumeration to
    rounding. Infeasible QPs (the torque rows and the normal band incompatible) are infeasible for both."""
    base = request.getfixturevalue("plan" if riccati == "continuous" else "plan_discrete")
    plan_ = _with_swing(base)
    tr = plan_.tracking
    exact = VBOCController(plan_, settings=QPSettings(solver="daqp"))
    tight = VBOCController(plan_, settings=QPSettings(solver="osqp", eps_abs=1e-10, eps_rel=1e-10, max_iter=100000))
    assert exact.torque_rows and exact.name == "vboc-daqp"
    rng = np.random.default_rng(21)
    n_torque_active = n_solved = 0
    for _ in range(80):
        k = int(rng.integers(len(tr.t_s)))
        st = _with_joint_angles(_perturbed(tr, k, rng, contact=rng.uniform(size=N_FEET) > 0.1), rng)
        a, b = exact.command(float(tr.t_s[k]), st), tight.command(float(tr.t_s[k]), st)
        assert a.qp_failed == b.qp_failed, (a.qp_status, b.qp_status)
        if a.qp_failed:
            assert "infeasible" in b.qp_status
            continue
        n_solved += 1
        np.testing.assert_allclose(a.forces_world_n, b.forces_world_n, rtol=0.0, atol=1e-5)
        M = exact._torque_block(st)                                   # (4, 3, 3) force -> torque / limit
        stance = tr.contact[k] & st.foot_contact
        n_torque_active += bool(np.any(np.abs(np.einsum("kij,kj->ki", M, a.forces_world_n)[stance]) > 1.0 - 1e-9))
        if riccati != "continuous":
            continue
        f_lqr = np.where(tr.contact[k][:, None], tr.forces_n[k], 0.0) + exact.lqr_du(float(tr.t_s[k]), a.error_state
                                                                                      ).reshape(N_FEET, 3)
        mu, band = exact.mu, exact.normal_band_n
        for i in range(N_FEET):
            if not stance[i]:
                np.testing.assert_array_equal(a.forces_world_n[i], 0.0)
                continue
            hi = min(exact.f_max_n, tr.forces_n[k, i, 2] + band)
            lo = min(max(exact.f_z_min_n, tr.forces_n[k, i, 2] - band), hi)
            A = np.vstack([[[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu],
                            [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], M[i], -M[i]])
            ref = _project_onto_polytope(f_lqr[i], A, np.concatenate([[0.0, 0.0, 0.0, 0.0, hi, -lo], np.ones(6)]))
            np.testing.assert_allclose(a.forces_world_n[i], ref, rtol=0.0, atol=1e-9 * max(1.0, np.abs(ref).max()))
    assert n_solved >= 60 and n_torque_active >= 10   # the draws do exercise the torque rows


def test_vboc_uses_osqp_when_H_is_not_a_multiple_of_the_identity(plan: Plan) -> None:
    """A weight other than c I keeps the QP coupled across axes: OSQP solves it, and its answer is optimal."""
    tr = plan.tracking
    weights = np.tile([1.0, 2.0, 0.5], N_FEET) * tr.R_weight[0, 0]
    skewed = dataclasses.replace(plan, tracking=dataclasses.replace(
        tr, qp_H=np.broadcast_to(np.diag(weights), tr.qp_H.shape).copy()))
    ctrl = VBOCController(skewed)
    assert not ctrl.closed_form
    rng = np.random.default_rng(14)
    k = len(tr.t_s) // 2
    s = _random_error_state(rng, scale=0.2)
    cmd = ctrl.command_error_state(k, s, np.ones(N_FEET, dtype=bool))
    assert cmd.qp_iterations > 0 and not cmd.qp_failed
    with pytest.raises(ValueError, match="solver"):
        QPSettings(solver="qpoases")


def test_tracking_state_shares_frozen_arrays_and_copies_the_rest(plan: Plan) -> None:
    """Read-only arrays owning their data are shared (nothing can change them); writable ones and views are copied."""
    tr = plan.tracking
    frozen = np.array(tr.com_pos_m[3])
    frozen.setflags(write=False)
    writable = np.array(tr.com_vel_mps[3])
    st = TrackingState(com_pos_world_m=frozen, R_world_body=tr.R[3], com_vel_world_mps=writable,
                       omega_body_radps=[0.0, 0.0, 0.0], foot_pos_world_m=tr.feet_m[3], foot_contact=tr.contact[3])
    assert st.com_pos_world_m is frozen
    assert st.com_vel_world_mps is not writable and st.R_world_body.base is None
    writable[0] += 1.0
    assert st.com_vel_world_mps[0] == tr.com_vel_mps[3, 0]
    for name in ("com_pos_world_m", "R_world_body", "com_vel_world_mps", "omega_body_radps", "foot_pos_world_m",
                 "foot_contact"):
        assert not getattr(st, name).flags.writeable
    assert st.omega_body_radps.dtype == np.float64 and st.foot_contact.dtype == bool


def _qp_cost(plan: Plan, k: int, s: np.ndarray, forces: np.ndarray) -> float:
    """The VBOC's QP objective du^T H du + 2 s^T G^T du of the forces (4, 3), du = f - f_d, in N^2 (over H's scale)."""
    tr = plan.tracking
    H, G = _qp_matrices(plan, k)
    du = (forces - np.where(tr.contact[k][:, None], tr.forces_n[k], 0.0)).reshape(-1)
    return float(du @ H @ du + 2.0 * s @ G.T @ du) / float(H[0, 0])


def _qp_matrices(plan: Plan, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The QP's H (12, 12) and G (12, 24) at sample k from their definitions: the continuous plan's R and
    B^T P (the paper's eq. 13); the discrete plan's tabulated one-step cost-to-go (checked against its own
    definition, R dt + B_d^T P_k+1 B_d and B_d^T P_k+1 A_d, in tests/test_riccati.py)."""
    tr = plan.tracking
    if tr.riccati == "continuous":
        H, G = tr.R_weight, tr.B[k].T @ tr.P[k]
        np.testing.assert_allclose(tr.qp_H[k], H, rtol=0, atol=0)
        np.testing.assert_allclose(tr.qp_G[k], G, rtol=1e-12, atol=1e-12 * np.abs(G).max())
        return H, G
    return tr.qp_H[k], tr.qp_G[k]


def _check_kkt(plan: Plan, k: int, s: np.ndarray, stance: np.ndarray, forces: np.ndarray, ctrl: VBOCController) -> None:
    """``forces`` (4, 3) solve the VBOC's QP at sample k: the objective's gradient in the stance feet's du
    is minus a non-negative combination of the active constraints' gradients (written here from U's
    definition), found by scipy's NNLS with a residual below 1e-3 of the gradient's size."""
    from scipy.optimize import nnls

    tr = plan.tracking
    mu, f_max, band = plan.spec.physics.mu, plan.spec.physics.f_max_n, ctrl.normal_band_n
    H, G = _qp_matrices(plan, k)
    f_d = np.where(tr.contact[k][:, None], tr.forces_n[k], 0.0)
    du = (forces - f_d).reshape(-1)
    feet = np.flatnonzero(stance)
    cols = np.concatenate([np.arange(3 * i, 3 * i + 3) for i in feet]) if len(feet) else np.zeros(0, int)
    grad = (2.0 * H @ du + 2.0 * G @ s)[cols] / H[0, 0]
    tol = 2.0 * (ctrl.settings.eps_abs + ctrl.settings.eps_rel * float(np.abs(forces).max())) + 1e-6
    normals = []                      # gradients of g(f) <= 0 for the constraints active at f
    for j, i in enumerate(feet):
        fx, fy, fz = forces[i]
        hi = min(f_max, f_d[i, 2] + band)
        lo = min(max(0.0, f_d[i, 2] - band), hi)
        for g_val, g_grad in ((fx - mu * fz, (1, 0, -mu)), (-fx - mu * fz, (-1, 0, -mu)),
                              (fy - mu * fz, (0, 1, -mu)), (-fy - mu * fz, (0, -1, -mu)),
                              (fz - hi, (0, 0, 1)), (lo - fz, (0, 0, -1))):
            assert g_val <= tol, f"constraint violated by {g_val:.3g} N"
            if g_val >= -tol:
                n = np.zeros(len(cols))
                n[3 * j:3 * j + 3] = g_grad
                normals.append(n)
    if not normals:
        assert np.linalg.norm(grad) <= 1e-3 * max(1.0, np.linalg.norm(2.0 * G @ s / H[0, 0]))
        return
    lam, residual = nnls(np.array(normals).T, -grad)
    assert residual <= 1e-3 * max(1.0, float(np.linalg.norm(2.0 * G @ s / H[0, 0]))), residual


def _scipy_qp(plan: Plan, k: int, s: np.ndarray, stance: np.ndarray, band_n: float) -> np.ndarray:
    """The VBOC's QP at sample k written from its definition and solved by scipy's SLSQP: (4, 3) forces.

    min du^T H du + 2 s^T G^T du over the stance feet's du (a swing foot's force is zero), subject to
    |f_x|, |f_y| <= mu f_z and max(0, f_dz - band) <= f_z <= min(f_max, f_dz + band), f = f_d + du,
    with H, G (:func:`_qp_matrices`), f_d, mu and f_max taken from the plan, nothing from the controller.
    """
    from scipy.optimize import minimize

    tr = plan.tracking
    mu, f_max = plan.spec.physics.mu, plan.spec.physics.f_max_n
    f_d = np.where(tr.contact[k][:, None], tr.forces_n[k], 0.0)
    H_k, G_k = _qp_matrices(plan, k)
    H = H_k / H_k[0, 0]                                        # scaled to N^2: the same minimiser
    g = G_k @ s / H_k[0, 0]
    feet = np.flatnonzero(stance)
    base = -f_d.reshape(-1)                                    # swing feet: f = 0

    def du_of(x: np.ndarray) -> np.ndarray:
        du = base.copy()
        for j, i in enumerate(feet):
            du[3 * i:3 * i + 3] = x[3 * j:3 * j + 3]
        return du

    def forces(x: np.ndarray) -> np.ndarray:
        return f_d + du_of(x).reshape(4, 3)

    def cons(x: np.ndarray) -> np.ndarray:
        f = forces(x)[feet]
        hi = np.minimum(f_max, f_d[feet, 2] + band_n)
        lo = np.minimum(np.maximum(0.0, f_d[feet, 2] - band_n), hi)
        return np.concatenate([mu * f[:, 2] - f[:, 0], mu * f[:, 2] + f[:, 0], mu * f[:, 2] - f[:, 1],
                               mu * f[:, 2] + f[:, 1], f[:, 2] - lo, hi - f[:, 2]])

    # The same objective up to a constant, centred on its unconstrained minimiser (SLSQP's tolerance is
    # on the objective's value: keep it near zero at the answer).
    du_free = -np.linalg.solve(H, g)

    x0 = np.zeros(3 * len(feet))
    if not len(feet):
        return forces(x0)
    e0 = du_of(x0) - du_free
    scale = max(float(e0 @ H @ e0), 1.0)          # SLSQP wants an objective of order one

    def cost(x: np.ndarray) -> float:
        e = du_of(x) - du_free
        return float(e @ H @ e) / scale

    def grad(x: np.ndarray) -> np.ndarray:
        full = 2.0 * H @ (du_of(x) - du_free) / scale
        return np.concatenate([full[3 * i:3 * i + 3] for i in feet])

    res = minimize(cost, x0, jac=grad, constraints=[{"type": "ineq", "fun": cons}], method="SLSQP",
                   options={"ftol": 1e-12, "maxiter": 500})
    assert res.success, res.message
    return forces(res.x)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("riccati", ["continuous", "discrete"])
def test_vboc_qp_solution_before_clipping_solves_the_qp(request: pytest.FixtureRequest, riccati: str, seed: int,
                                                         solver: str) -> None:
    """The QP's own answer (OSQP's iterate before the final clip into U; the closed form's projection) solves
    the QP as defined, on seeded random error states and contacts, for both Riccati methods' QPs: OSQP's
    by the KKT conditions written from U, the closed form's inside U and no costlier than SLSQP's answer.
    A wrong pyramid row or band would show here, where the clip cannot hide it."""
    base = request.getfixturevalue("plan" if riccati == "continuous" else "plan_discrete")
    plan_with_swing = _with_swing(base)
    tr = plan_with_swing.tracking
    ctrl = VBOCController(plan_with_swing, settings=QPSettings(solver=solver))
    assert ctrl.mu == plan_with_swing.spec.physics.mu and ctrl.f_max_n == plan_with_swing.spec.physics.f_max_n
    rng = np.random.default_rng(100 + seed)
    n_active = 0
    for _ in range(12):
        k = int(rng.integers(len(tr.t_s)))
        stance = tr.contact[k] & (rng.uniform(size=N_FEET) > 0.2)
        s = _random_error_state(rng, scale=float(rng.choice([2.0, 5.0, 20.0])))
        cmd = ctrl.command_error_state(k, s, stance)
        assert not cmd.qp_failed, cmd.qp_status
        f_d = np.where(tr.contact[k][:, None], tr.forces_n[k], 0.0)
        # DAQP's answer before the clip, like OSQP's; DAQP's is exact, like the closed form's.
        exact = ctrl.closed_form or solver == "daqp"
        x = None if ctrl.closed_form else (ctrl._qp_x if solver == "daqp" else ctrl._osqp.solution.x)
        own = cmd.forces_world_n if ctrl.closed_form else f_d + np.asarray(x).reshape(N_FEET, 3)
        expected = _scipy_qp(plan_with_swing, k, s, stance, ctrl.normal_band_n)
        if not ctrl.closed_form:
            # SLSQP is not accurate enough to judge OSQP here (it stops cN to dN off near the vertices of U
            # once the terminal landing weight makes the QP's linear term large, and the discrete QP couples
            # the feet). Certify OSQP's answer instead: feasible to OSQP's tolerance, and optimal: the QP's
            # gradient there is a non-negative combination of the active constraints' normals (KKT), the
            # multipliers found by scipy's NNLS, to a small residual. (The closed form is checked below:
            # inside U and no costlier than SLSQP's answer.)
            _check_kkt(plan_with_swing, k, s, stance, own, ctrl)
        # ... inside U (OSQP's iterate up to its tolerance, the closed form exactly) and, exact, no costlier.
        # OSQP's iterate is inside U to its residual tolerance, eps_abs + eps_rel * |f| (twice, for its scaling).
        osqp_tol = 2.0 * (ctrl.settings.eps_abs + ctrl.settings.eps_rel * float(np.abs(own).max()))
        # (DAQP's iterate meets a swing foot's equality rows f = 0 to the rounding of its KKT solve on forces of
        # ~100 N, ~1e-14 N, not to the bit: 1e-8 N.)
        _check_in_U(ctrl, k, own, stance, tol_n=(CONSTRAINT_TOL_N if ctrl.closed_form else 1e-8 if exact
                                                  else max(osqp_tol, 2e-3)))
        if exact:
            best = _qp_cost(plan_with_swing, k, s, expected)
            assert _qp_cost(plan_with_swing, k, s, own) <= best + 1e-9 * abs(best) + 1e-9
        lqr = np.where(stance[:, None], tr.forces_n[k] + ctrl.lqr_du(float(tr.t_s[k]), s).reshape(N_FEET, 3), 0.0)
        n_active += not np.allclose(expected, lqr, atol=1e-2)
    assert n_active >= 4  # the draws do exercise the constraints


def test_vboc_on_a_shared_workspace_commands_what_its_own_does(plan: Plan, plan_discrete: Plan) -> None:
    """A VBOC on another's OSQP workspace (share_qp_with, take_qp: a replan's) commands what one with its own
    does, to OSQP's tolerance, though the other ticked on it last with another plan's P; and taking it back
    gives the other its own commands again."""
    tr = plan_discrete.tracking
    rng = np.random.default_rng(7)
    states = [_perturbed(tr, k, rng) for k in range(0, len(tr.t_s), 3)]
    own = VBOCController(plan_discrete)
    other = VBOCController(plan)
    shared = VBOCController(plan_discrete, share_qp_with=other)

    def run(ctrl: VBOCController) -> np.ndarray:
        ctrl.take_qp()
        return np.array([ctrl.command(float(tr.t_s[3 * i]), st).forces_world_n for i, st in enumerate(states)])

    first_other = run(other)
    np.testing.assert_allclose(run(shared), run(own), atol=1e-2)
    np.testing.assert_allclose(run(other), first_other, atol=1e-2)
    with pytest.raises(ValueError, match="share_qp_with"):
        VBOCController(plan_discrete, settings=QPSettings(eps_abs=1e-4), share_qp_with=other)
