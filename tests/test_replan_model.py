"""vboc-replan's model correction (issue 13): the online mass and friction estimates (MassScaleEstimator,
FrictionEstimator) on synthetic states with a known answer, the takeoff NLP's mass-scale parameter, and a
replan for a known mass reaching the target where the model's misses it."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from jumpcli.constants import GRAVITY_MPS2, GRAVITY_WORLD_MPS2, N_FEET
from jumpcli.control.replan import (CONTACT_GUARD_S, MASS_MIN_TICKS, MASS_MODEL_BAND, FrictionEstimator,
                                    MassScaleEstimator, ReplanningVBOC, ReplanSettings)
from jumpcli.control.takeoff import TrackingState
from jumpcli.plan import trajopt
from jumpcli.plan.planner import Plan
from jumpcli.plan.srb import STATE_DIM, srb_step_sym
from jumpcli.robots.params import RobotParams

DT_S = 0.002
MODEL_KG = 9.0


def _forces(k: int) -> np.ndarray:
    """(4, 3) a takeoff-like push at tick k: a vertical ramp over the weight, forward and sideways parts that vary."""
    total = np.array([20.0 * math.sin(0.05 * k), 8.0 * math.cos(0.11 * k), MODEL_KG * GRAVITY_MPS2 * (1.0 + 0.02 * k)])
    return np.tile(total / N_FEET, (N_FEET, 1))


def _feed(est: MassScaleEstimator, mass_kg: float, ticks: int, v0: np.ndarray,
          extra: dict[int, tuple[np.ndarray, np.ndarray]] | None = None) -> np.ndarray:
    """Drive ``est`` with the exact motion of a point mass ``mass_kg`` under the forces it is told it commands
    (held over each tick), gravity and, at the ticks of ``extra``, an uncommanded force with the feet seen
    down given (a foot that came down early). Returns the last velocity."""
    v = np.asarray(v0, dtype=float).copy()
    down = np.ones(N_FEET, dtype=bool)
    for k in range(ticks):
        uncommanded, seen = (np.zeros(3), down) if extra is None or k not in extra else extra[k]
        est.observe(k * DT_S, v, seen)
        f = _forces(k)
        est.commanded(f)
        v = v + DT_S * ((f.sum(axis=0) + uncommanded) / mass_kg + GRAVITY_WORLD_MPS2)
    return v


def test_the_estimate_gives_back_a_known_mass_scale() -> None:
    """A point mass 15 % heavier than the model, commanded forces delivered exactly, starting at a speed:
    the estimate is 1.15 to rounding, with a standard error of nothing, and trusted; 15 % lighter likewise."""
    for scale in (1.15, 0.85):
        est = MassScaleEstimator(MODEL_KG, DT_S)
        _feed(est, scale * MODEL_KG, 120, v0=np.array([0.3, -0.1, 0.05]))
        e = est.estimate()
        assert e.scale == pytest.approx(scale, rel=1e-9)
        assert e.rel_std < 1e-6 and e.trusted and e.used_scale == e.scale
        # The guard's ticks at the run's start, and at its end (not yet closed: its end may be a contact change), are not used.
        assert e.ticks == 120 - 2 * int(round(CONTACT_GUARD_S / DT_S))


def test_a_push_nobody_commanded_at_a_contact_change_does_not_bias_the_estimate() -> None:
    """A foot seen down that was given no force (an early touchdown) pushing 200 N for 6 ticks: the run ends
    there and a new one starts, so the estimate stays exact; without the contact seen, the same push
    (an unmodelled force) reads as a lighter robot."""
    extra = {k: (np.array([0.0, 0.0, 200.0]), np.array([True, True, True, False]) if k % 2 else np.ones(N_FEET, bool))
             for k in range(60, 66)}
    est = MassScaleEstimator(MODEL_KG, DT_S)
    _feed(est, 1.15 * MODEL_KG, 160, v0=np.zeros(3), extra=extra)
    assert est.estimate().scale == pytest.approx(1.15, rel=1e-9)
    blind = {k: (f, np.ones(N_FEET, dtype=bool)) for k, (f, _) in extra.items()}
    est = MassScaleEstimator(MODEL_KG, DT_S)
    _feed(est, 1.15 * MODEL_KG, 160, v0=np.zeros(3), extra=blind)
    assert est.estimate().scale < 1.14


def test_the_estimate_is_trusted_only_when_it_is_sure_and_off_the_model() -> None:
    """Untrusted (the model's scale used) before MASS_MIN_TICKS ticks, under noise until its standard error is
    small, and within MASS_MODEL_BAND of the model; an unseen takeoff gives the model."""
    est = MassScaleEstimator(MODEL_KG, DT_S)
    assert est.estimate().used_scale == 1.0 and not est.estimate().trusted
    guard = int(round(CONTACT_GUARD_S / DT_S))
    _feed(est, 1.15 * MODEL_KG, 2 * guard + MASS_MIN_TICKS - 1, v0=np.zeros(3))
    assert not est.estimate().trusted and est.estimate().used_scale == 1.0
    near = MassScaleEstimator(MODEL_KG, DT_S)
    _feed(near, (1.0 + 0.5 * MASS_MODEL_BAND) * MODEL_KG, 120, v0=np.zeros(3))
    assert near.estimate().scale == pytest.approx(1.0 + 0.5 * MASS_MODEL_BAND, rel=1e-9)
    assert not near.estimate().trusted and near.estimate().used_scale == 1.0
    # 5 cm/s of velocity noise a tick (the robustness sweep's): a wide estimate early, trusted later, near 1.15.
    rng = np.random.default_rng(0)
    noisy = MassScaleEstimator(MODEL_KG, DT_S)
    v = np.zeros(3)
    early = None
    for k in range(250):
        noisy.observe(k * DT_S, v + rng.normal(0.0, 0.05, 3), np.ones(N_FEET, dtype=bool))
        f = _forces(k)
        noisy.commanded(f)
        v = v + DT_S * (f.sum(axis=0) / (1.15 * MODEL_KG) + GRAVITY_WORLD_MPS2)
        if k == 2 * guard + MASS_MIN_TICKS:
            early = noisy.estimate()
    assert early is not None and not early.trusted
    late = noisy.estimate()
    assert late.trusted and late.scale == pytest.approx(1.15, abs=3 * late.rel_std * late.scale)


def test_the_mass_scale_parameter_at_1_is_the_models_dynamics_bit_for_bit(robot: RobotParams) -> None:
    """The NLP's step with the mass as the model's times the parameter: at 1 the same numbers as the model's mass
    (the planner's results stay bit-identical), at 1.15 those of a robot 15 % heavier."""
    x, feet, forces, s = ca.SX.sym("x", STATE_DIM), ca.SX.sym("feet", 12), ca.SX.sym("f", 12), ca.SX.sym("s")
    I = np.asarray(robot.inertia_body_kgm2)
    scaled = ca.Function("scaled", [x, feet, forces, s], [srb_step_sym(x, feet, forces, robot.mass_kg * s, I, "zyx", 0.01)])
    rng = np.random.default_rng(1)
    for _ in range(5):
        args = (rng.normal(size=STATE_DIM), rng.normal(size=12), 30.0 * rng.normal(size=12))
        for scale in (1.0, 1.15):
            plain = ca.Function("plain", [x, feet, forces], [srb_step_sym(x, feet, forces, robot.mass_kg * scale, I, "zyx", 0.01)])
            got, want = np.asarray(scaled(*args, scale)).ravel(), np.asarray(plain(*args)).ravel()
            assert np.array_equal(got, want) if scale == 1.0 else np.allclose(got, want, rtol=1e-14, atol=1e-14)


def _translate(X0: np.ndarray, forces: np.ndarray, dts: np.ndarray, mass_kg: float) -> tuple[np.ndarray, np.ndarray]:
    """The COM's exact motion (position, velocity) of a body of ``mass_kg`` under each interval's constant total force."""
    p, v = X0[0:3].copy(), X0[6:9].copy()
    for f, h in zip(forces.sum(axis=1), dts):
        a = f / mass_kg + GRAVITY_WORLD_MPS2
        p, v = p + h * v + 0.5 * h * h * a, v + h * a
    return p, v


def _landing_xy(p: np.ndarray, v: np.ndarray, z_m: float) -> np.ndarray:
    """Where a ballistic flight from (p, v) comes down to the height ``z_m``: its COM (x, y), m."""
    t = (v[2] + math.sqrt(v[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p[2] - z_m))) / GRAVITY_MPS2
    return p[0:2] + v[0:2] * t


def test_a_replan_for_the_robots_mass_lands_it_on_the_target(bundled_plans: dict[str, Plan], robot: RobotParams) -> None:
    """forward_jump's robot 15 % heavier than planned, seen a third of the way into the takeoff, behind the plan
    (its COM moved under the planned forces at that mass): the replan for scale 1.15 plans forces whose exact
    effect on that robot lifts it off where its landing is the plan's prediction and the target (within 5 mm);
    the replan for the model's mass misses by over 5 cm (the robot under-delivers what it plans)."""
    plan = bundled_plans["forward_jump"]
    m_true = 1.15 * robot.mass_kg
    c = ReplanningVBOC(plan, ReplanSettings(clock="none", rate_hz=50.0))
    tick = 40                                   # a replan tick at 50 Hz (every 10th)
    j, t_knots = c._horizon(tick)
    grid = np.asarray(plan.reference.t_knots_s)
    # The state seen: the plan's attitude and feet at the tick, the COM moved by the plan's forces at m_true.
    before = np.diff(np.concatenate([grid[:j + 1], [t_knots[0]]]))
    p, v = _translate(plan.X[0], plan.forces_n[:j + 1], before, m_true)
    on_plan = TrackingState.from_plan(plan.tracking, tick)
    state = TrackingState(com_pos_world_m=p, R_world_body=on_plan.R_world_body, com_vel_world_mps=v,
                          omega_body_radps=on_plan.omega_body_radps, foot_pos_world_m=on_plan.foot_pos_world_m,
                          foot_contact=on_plan.foot_contact)
    ref, warm = c._remaining_reference(j, t_knots, state)
    dts = np.diff(t_knots)
    target = plan.reference.target_com_world_m
    miss = {}
    for scale in (1.0, 1.15):
        sol = trajopt.solve_remaining(plan.spec, ref, robot, dts, warm, mass_scale=scale)
        assert sol.success
        p_lo, v_lo = _translate(sol.X[0], sol.forces_world_n, dts, m_true)
        landing = _landing_xy(p_lo, v_lo, float(target[2]))
        miss[scale] = float(np.linalg.norm(landing - target[0:2]))
        if scale == 1.15:
            # The plan's own liftoff is that robot's: the NLP's dynamics are its.
            assert np.allclose(sol.X[-1, 0:3], p_lo, atol=1e-9) and np.allclose(sol.X[-1, 6:9], v_lo, atol=1e-9)
            predicted = _landing_xy(sol.X[-1, 0:3], sol.X[-1, 6:9], float(target[2]))
            assert np.linalg.norm(predicted - landing) < 1e-9
    assert miss[1.15] < 0.005 and miss[1.0] > 0.05, miss        # 1.5 mm and 18.5 cm


def _slide(est: FrictionEstimator, mu_ground: float, ticks: int, lose_at: int | None, planned_down_then: bool,
           foot0_load: float = 1.0) -> None:
    """Drive ``est`` through a push whose forces ask foot 0 for a friction of 1.2 (the others 0.3) while the ground
    gives ``mu_ground`` (foot 0 sliding at the cone's edge) and ``foot0_load`` of foot 0's normal force, the
    feet seen down, commanded and planned down; from tick ``lose_at`` on foot 0 is seen off the ground (its plan
    still down if ``planned_down_then``)."""
    v = np.zeros(3)
    for k in range(ticks):
        seen = np.ones(N_FEET, dtype=bool)
        planned = np.ones(N_FEET, dtype=bool)
        if lose_at is not None and k >= lose_at:
            seen[0] = False
            planned[0] = planned_down_then
        est.observe(k * DT_S, v, seen, planned, MODEL_KG)
        f_z = MODEL_KG * GRAVITY_MPS2 * (1.5 + 0.01 * k) / N_FEET
        commanded = np.array([[1.2 * f_z, 0.0, f_z]] + [[0.3 * f_z, 0.1 * f_z, f_z]] * (N_FEET - 1))
        commanded[~seen] = 0.0
        est.commanded(commanded)
        ground = commanded.copy()
        ground[0, 2] *= foot0_load
        ground[0, 0] = min(ground[0, 0], mu_ground * ground[0, 2])
        v = v + DT_S * (ground.sum(axis=0) / MODEL_KG + GRAVITY_WORLD_MPS2)


def test_the_friction_read_at_a_slip_is_the_grounds() -> None:
    """A foot sliding on friction 0.5 (the plan's 1.5) while the others hold, then seen off the ground mid-stance:
    the estimate is 0.5; without the foot lost, lost where its plan lifts it (the liftoff), or lost unloaded (a
    foot that lifts rather than slides: a push tipping the trunk), the model's stays."""
    est = FrictionEstimator(1.5, DT_S)
    _slide(est, 0.5, 40, lose_at=30, planned_down_then=True)
    assert est.mu == pytest.approx(0.5, rel=1e-9) and est.slips == 1
    for lose_at, planned, load in ((None, True, 1.0), (30, False, 1.0), (30, True, 0.2)):
        est = FrictionEstimator(1.5, DT_S)
        _slide(est, 0.5, 40, lose_at=lose_at, planned_down_then=planned, foot0_load=load)
        assert est.mu == 1.5 and est.slips == 0, (lose_at, planned, load)
    # The ground's friction above the plan's: nothing slides beyond it, the model's stays.
    est = FrictionEstimator(0.4, DT_S)
    _slide(est, 1.0, 40, lose_at=30, planned_down_then=True)
    assert est.mu == 0.4


def test_a_gap_jump_on_slippery_ground_replans_for_the_friction_it_reads(bundled_plans: dict[str, Plan]) -> None:
    """gap_jump (planned for friction 1.5) on ground of 0.5, replanned with no time charged: once its feet slip the
    replans plan for the friction read, and each gets a VBOC of that friction (its own OSQP workspace: the shared
    one's constraint matrix is the plan's friction's; sharing it failed every such replan, and a shank struck the
    gap's wall); the jump lands."""
    from jumpcli.run.track import TrackOptions, run_track

    r = run_track(bundled_plans["gap_jump"], TrackOptions(controller="vboc-replan", friction_mu=0.5,
                                                           replan_clock="none"))
    read = [x for x in r.replans if x["mu"] < 1.5]
    assert read and all(abs(x["mu"] - 0.5) < 0.1 for x in read)
    assert sum(x["status"] == "accepted" for x in read) >= len(read) - 1, [x["message"] for x in read]
    assert r.metrics.success, r.metrics.failures
