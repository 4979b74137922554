"""jumpcli.control.gait: gait parameters, the gait clock, the force QP, contact handling and closed-loop gaits.

The closed-loop runs (one per gait and speed, about 4.8 s of simulated time each) are made
once per module and checked by several tests.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2, N_FEET
from jumpcli.errors import InputError
from jumpcli.control.gait import (
    GAITS,
    MPC_SOLVERS,
    ConvexMPC,
    GaitParams,
    GaitRun,
    LocomotionController,
    euler_zyx,
    gait_offsets,
    run_gait,
    speed_ramp,
)
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import mini_cheetah
from jumpcli.sim.simulation import Simulation

# The default robot's top run-up speed (1.3 m/s for the Mini Cheetah).
SPEED_MAX_MPS = mini_cheetah().top_speed_mps

FR, FL, HR, HL = range(N_FEET)
STAND_S = 0.3
RAMP_S = 1.5
HOLD_S = 3.0
# Stand, ramp, then 3 s of steady gait (12 whole cycles of 0.25 s) and a tick of slack.
DURATION_S = STAND_S + RAMP_S + HOLD_S + 0.02
CASES = [("pronk", 1.0), ("bound", 1.0), ("trot", 1.0), ("trot", 1.3)]


def _one_line_error(excinfo: pytest.ExceptionInfo, field: str) -> str:
    message = str(excinfo.value)
    assert "\n" not in message
    assert field in message
    return message


# --------------------------------------------------------------------------- parameters


def test_gait_params_defaults_per_gait() -> None:
    """Every gait resolves to positive robot-sized defaults and one QP horizon per cycle; the gaits' feet are
    grouped by where the legs are (bound: front pair, hind pair; trot: the diagonals)."""
    robot = mini_cheetah()
    for gait in GAITS:
        g = GaitParams(gait=gait).resolved(robot)
        assert g.period_s > 0 and 0 < g.duty < 1 and g.swing_height_m > 0 and g.body_height_m > 0
        assert math.isclose(g.stance_s + g.swing_s, g.period_s)
        assert math.isclose(g.mpc_step_s * g.mpc_horizon, g.period_s)
    assert gait_offsets("pronk", robot) == (0.0, 0.0, 0.0, 0.0)
    bound = gait_offsets("bound", robot)
    assert bound[FR] == bound[FL] != bound[HR] == bound[HL]
    trot = gait_offsets("trot", robot)
    assert trot[FR] == trot[HL] != trot[FL] == trot[HR]
    # An explicit value overrides the gait's default; the params are frozen.
    assert GaitParams(gait="trot", period_s=0.4).period_s == 0.4
    with pytest.raises(dataclasses.FrozenInstanceError):
        GaitParams().duty = 0.3  # type: ignore[misc]


@pytest.mark.parametrize("kwargs, field", [
    (dict(gait="gallop"), "gait"),
    (dict(gait=3), "gait"),
    (dict(period_s=0.01), "period_s"),
    (dict(duty=1.0), "duty"),
    (dict(duty="half"), "duty"),
    (dict(body_height_m=math.nan), "body_height_m"),
    (dict(mu=0.0), "mu"),
    (dict(f_min_n=200.0, f_max_n=150.0), "f_min_n"),
    (dict(mpc_horizon=0), "mpc_horizon"),
    (dict(mpc_every_ticks=2.5), "mpc_every_ticks"),
    (dict(q_weights=(1.0, 2.0)), "q_weights"),
    (dict(swing_kp=(1.0, -1.0, 1.0)), "swing_kp"),
    (dict(swing_control="magic"), "swing_control"),
    (dict(mpc_solver="magic"), "mpc_solver"),
    (dict(torque_mapping="psychic"), "torque_mapping"),
])
def test_gait_params_reject_bad_values(kwargs: dict, field: str) -> None:
    with pytest.raises(InputError) as excinfo:
        GaitParams(**kwargs)
    _one_line_error(excinfo, field)


@pytest.mark.parametrize("speed", [-0.1, SPEED_MAX_MPS + 0.01, math.inf, math.nan, "fast", True])
def test_run_gait_rejects_speed_out_of_range(speed: object) -> None:
    with pytest.raises(InputError) as excinfo:
        run_gait(Simulation(), "trot", speed, 1.0)  # type: ignore[arg-type]
    _one_line_error(excinfo, "speed_mps")


def test_run_gait_rejects_bad_gait_and_duration() -> None:
    sim = Simulation()
    with pytest.raises(InputError) as excinfo:
        run_gait(sim, "gallop", 1.0, 1.0)
    assert "gallop" in _one_line_error(excinfo, "gait")
    for duration in (0.0, -1.0, 100.0, math.nan):
        with pytest.raises(InputError) as excinfo:
            run_gait(sim, "trot", 1.0, duration)
        _one_line_error(excinfo, "duration_s")


def test_command_rejects_speed_out_of_range(robot: RobotParams) -> None:
    sim = Simulation()
    ctl = LocomotionController(robot, GaitParams(gait="trot"), sim)
    ms = sim.reset_to_stand()
    with pytest.raises(InputError) as excinfo:
        ctl.command(0.0, ms, 2.0)
    _one_line_error(excinfo, "v_cmd_mps")


def test_speed_ramp_is_smooth_and_bounded() -> None:
    t = np.linspace(0.0, 3.0, 301)
    v = np.array([speed_ramp(x, 0.5, 1.5, 1.2) for x in t])
    assert v[0] == 0.0 and v[t <= 0.5].max() == 0.0 and v[-1] == pytest.approx(1.2)
    assert np.all(np.diff(v) >= 0.0) and v.max() <= 1.2
    # Zero slope at both ends of the ramp (smoothstep).
    assert speed_ramp(0.5 + 1e-4, 0.5, 1.5, 1.2) < 1e-6
    assert 1.2 - speed_ramp(2.0 - 1e-4, 0.5, 1.5, 1.2) < 1e-6


# --------------------------------------------------------------------------- gait clock


def test_phase_clock_per_gait(robot: RobotParams) -> None:
    sim = Simulation()
    for gait in GAITS:
        g = GaitParams(gait=gait).resolved(robot)
        ctl = LocomotionController(robot, g, sim)
        ctl.reset(gait_start_s=1.0)
        before = ctl.phase(0.4)
        assert not before.walking and before.scheduled_stance.all()
        assert before.time_to_next_cycle_s == pytest.approx(0.6)
        assert before.next_cycle_start_s == pytest.approx(1.0)
        # Sample a whole cycle: who is down together.
        ts = 1.0 + 2 * g.period_s + np.arange(0.0, g.period_s, CTRL_DT_S)
        stance = np.array([ctl.phase(t).scheduled_stance for t in ts])
        assert stance.mean() == pytest.approx(g.duty, abs=0.02)
        same = lambda a, b: float(np.mean(stance[:, a] == stance[:, b]))  # noqa: E731
        if gait == "pronk":
            assert all(same(FR, k) == 1.0 for k in range(N_FEET))
        elif gait == "bound":
            assert same(FR, FL) == 1.0 and same(HR, HL) == 1.0 and same(FR, HR) < 0.05
        else:
            assert same(FR, HL) == 1.0 and same(FL, HR) == 1.0 and same(FR, FL) < 0.05
        # Phase 0 is the first group's touchdown; the next cycle start is where the phase wraps.
        mid = ctl.phase(1.0 + 3.3 * g.period_s)
        assert mid.cycle_index == 3 and mid.cycle_phase == pytest.approx(0.3)
        assert mid.next_cycle_start_s == pytest.approx(1.0 + 4 * g.period_s)
        start = ctl.phase(1.0 + 5 * g.period_s)
        assert start.cycle_index == 5 and start.cycle_phase == pytest.approx(0.0, abs=1e-9)
        assert start.scheduled_stance[FR] and np.all(start.foot_phase[start.scheduled_stance] < 1e-6)


# --------------------------------------------------------------------------- the QP


def _mpc(robot: RobotParams, gait: str = "trot", solver: str = "daqp", **kw: float) -> ConvexMPC:
    g = GaitParams(gait=gait).resolved(robot)
    return ConvexMPC(robot.mass_kg, robot.inertia_body_kgm2, g.mpc_horizon, g.mpc_step_s, g.q_weights,
                     g.r_weight, kw.get("mu", g.mu), kw.get("f_min_n", g.f_min_n), kw.get("f_max_n", g.f_max_n),
                     solver=solver, eps=kw.get("eps", 1e-4), max_iter=int(kw.get("max_iter", 400)))


def _standing_problem(robot: RobotParams, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x0 = np.zeros(12)
    x0[5] = robot.com_height_stand_m
    x_ref = np.tile(x0, (n, 1))
    lever = np.tile(robot.foot_pos_stand_body_m, (n, 1, 1))
    return x0, x_ref, lever


def _assert_in_constraints(forces: np.ndarray, stance: np.ndarray, mu: float, f_min: float, f_max: float) -> None:
    fz = forces[..., 2]
    assert np.all(np.abs(forces[..., 0]) <= mu * fz + 1e-9)
    assert np.all(np.abs(forces[..., 1]) <= mu * fz + 1e-9)
    assert np.all(fz[stance] >= f_min - 1e-9) and np.all(fz[stance] <= f_max + 1e-9)
    assert np.all(forces[~stance] == 0.0)


@pytest.mark.parametrize("solver", MPC_SOLVERS)
def test_qp_static_stance_carries_the_weight(robot: RobotParams, solver: str) -> None:
    mpc = _mpc(robot, solver=solver)
    x0, x_ref, lever = _standing_problem(robot, mpc.N)
    stance = np.ones((mpc.N, N_FEET), dtype=bool)
    sol = mpc.solve(x0, np.eye(3), x_ref, lever, stance)
    assert sol.ok, sol.status
    _assert_in_constraints(sol.forces_world_n, stance, mpc.mu, mpc.f_min_n, mpc.f_max_n)
    total = sol.forces_world_n[0].sum(axis=0)
    assert total[2] == pytest.approx(robot.mass_kg * GRAVITY_MPS2, rel=5e-3)
    assert np.all(np.abs(total[:2]) < 0.5)
    # Every foot carries its part; the prediction stays at the reference.
    assert np.all(sol.forces_world_n[0, :, 2] > 0.2 * robot.weight_n / N_FEET)
    assert np.abs(sol.states[:, 3:6] - x_ref[:, 3:6]).max() < 1e-3


@pytest.mark.parametrize("solver", MPC_SOLVERS)
def test_qp_respects_friction_normal_bounds_and_swing(robot: RobotParams, solver: str) -> None:
    """Large errors and stance patterns of every gait: the answer stays in the pyramid and bounds."""
    rng = np.random.default_rng(3)
    mpc = _mpc(robot, solver=solver, mu=0.4, f_min_n=5.0, f_max_n=60.0)
    x0_nom, x_ref, lever = _standing_problem(robot, mpc.N)
    patterns = {
        "pronk": np.array([[True] * 4] * 5 + [[False] * 4] * 5),
        "bound": np.array([[True, True, False, False]] * 5 + [[False, False, True, True]] * 5),
        "trot": np.array([[True, False, False, True]] * 5 + [[False, True, True, False]] * 5),
    }
    for name, stance in patterns.items():
        for _ in range(5):
            x0 = x0_nom + rng.normal(size=12) * np.r_[0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 1, 1, 1, 0.5, 0.5, 0.5]
            x_ref_k = x_ref.copy()
            x_ref_k[:, 9] = rng.uniform(0.0, SPEED_MAX_MPS)
            sol = mpc.solve(x0, np.eye(3), x_ref_k, lever, stance)
            assert sol.ok, (name, sol.status)
            _assert_in_constraints(sol.forces_world_n, stance, 0.4, 5.0, 60.0)


@pytest.mark.parametrize("solver", MPC_SOLVERS)
def test_qp_prediction_matches_the_srb_dynamics(robot: RobotParams, solver: str) -> None:
    """The QP's predicted states follow from its own forces.

    Exactly (to OSQP's tolerance) under the continuous linear model it discretises, the
    forces held over each step (checks the trapezoid rows and every sign), and closely under
    the method's nonlinear SRB (jumpcli.plan.srb: Euler ZYX, body-frame rates, gyroscopic term),
    feet fixed in the world: the difference is the small-angle model's, a fraction of the
    motion itself.
    """
    from jumpcli.plan.srb import srb_function

    f = srb_function(robot.mass_kg, robot.inertia_body_kgm2, "zyx")
    mpc = _mpc(robot, solver=solver)
    x0, x_ref, _ = _standing_problem(robot, mpc.N)
    x0[0:3] = (0.03, -0.02, 0.01)        # roll, pitch, yaw
    x0[6:9] = (0.2, -0.3, 0.1)           # world angular velocity
    x0[9:12] = (0.3, 0.0, -0.1)
    x_ref[:, 9] = 0.3
    R0 = _rotation_zyx(x0[0:3])
    feet = robot.foot_pos_stand_body_m + x0[3:6]
    com_path = x0[3:6] + np.outer((np.arange(mpc.N) + 0.5) * mpc.dt, x_ref[0, 9:12])
    lever = feet[None] - com_path[:, None, :]
    stance = np.ones((mpc.N, N_FEET), dtype=bool)
    sol = mpc.solve(x0, R0, x_ref, lever, stance)
    assert sol.ok

    yaw = x0[2]
    Rzt = np.array([[math.cos(yaw), math.sin(yaw), 0.0], [-math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    inv_I = np.linalg.inv(R0 @ robot.inertia_body_kgm2 @ R0.T)

    def linear(x: np.ndarray, k: int) -> np.ndarray:
        u = sol.forces_world_n[k]
        torque = np.cross(lever[k], u).sum(axis=0)
        return np.r_[Rzt @ x[6:9], x[9:12], inv_I @ torque, u.sum(axis=0) / robot.mass_kg - [0, 0, GRAVITY_MPS2]]

    def rk4(fun, x: np.ndarray, h: float) -> np.ndarray:
        k1 = fun(x)
        k2 = fun(x + 0.5 * h * k1)
        k3 = fun(x + 0.5 * h * k2)
        k4 = fun(x + h * k3)
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    x = x0.copy()
    # Nonlinear SRB state: [p, Theta (zyx: yaw, pitch, roll), v, w_body].
    s = np.r_[x0[3:6], x0[2], x0[1], x0[0], x0[9:12], R0.T @ x0[6:9]]
    nonlinear = []
    h = mpc.dt / 20
    for k in range(mpc.N):
        u = sol.forces_world_n[k].ravel()
        for _ in range(20):
            x = rk4(lambda y: linear(y, k), x, h)
            s = rk4(lambda y: np.asarray(f(y, feet.ravel(), u)).ravel(), s, h)
        assert np.allclose(x, sol.states[k], atol=2e-3), (k, np.abs(x - sol.states[k]).max())
        R = _rotation_zyx(s[[5, 4, 3]])
        nonlinear.append(np.r_[euler_zyx(R), s[0:3], R @ s[9:12], s[6:9]])
    # Nonlinear, over the first 0.1 s: within a fifth of each quantity's own excursion (a
    # sign error would be off by about twice it). The QP answers a 0.3 rad/s error with
    # about 40 rad/s^2, so the lever arms' drift within a step shows, and open loop (no
    # re-solve) the plan's errors grow along the horizon.
    n = 4
    nonlinear = np.array(nonlinear)[:n]
    pred = sol.states[:n]
    for rows in (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)):
        excursion = np.abs(pred[:, rows] - x0[rows]).max()
        assert np.abs(nonlinear[:, rows] - pred[:, rows]).max() <= 0.2 * excursion + 1e-3, rows
    assert np.abs(pred[:, 6:9] - x0[6:9]).max() > 0.3 and np.abs(pred[:, 0:3] - x0[0:3]).max() > 0.01


def test_qp_condensed_daqp_equals_the_sparse_qp(robot: RobotParams) -> None:
    """DAQP on the condensed QP reaches the sparse QP's optimum: OSQP's to 1e-10 agrees within 1e-3 N and its
    predicted states within 1e-5 (OSQP's residue), on every gait's stance patterns, large errors and active
    friction and force bounds (at the default 1e-4 OSQP is off by up to several N)."""
    rng = np.random.default_rng(5)
    daqp_mpc = _mpc(robot, solver="daqp", f_min_n=5.0, f_max_n=60.0)
    tight = _mpc(robot, solver="osqp", f_min_n=5.0, f_max_n=60.0, eps=1e-10, max_iter=100000)
    x0_nom, x_ref, lever = _standing_problem(robot, daqp_mpc.N)
    patterns = [np.ones((daqp_mpc.N, N_FEET), dtype=bool),
                np.array([[True] * 4] * 5 + [[False] * 4] * 5),
                np.array([[True, True, False, False]] * 5 + [[False, False, True, True]] * 5),
                np.array([[True, False, False, True]] * 5 + [[False, True, True, False]] * 5),
                np.zeros((daqp_mpc.N, N_FEET), dtype=bool)]
    active = 0
    for stance in patterns:
        for _ in range(4):
            x0 = x0_nom + rng.normal(size=12) * np.r_[0.1, 0.1, 0.1, 0.05, 0.05, 0.05, 1, 1, 1, 0.5, 0.5, 0.5]
            x_ref_k = x_ref.copy()
            x_ref_k[:, 9] = rng.uniform(0.0, SPEED_MAX_MPS)
            R = _rotation_zyx(x0[0:3])
            a, b = daqp_mpc.solve(x0, R, x_ref_k, lever, stance), tight.solve(x0, R, x_ref_k, lever, stance)
            assert a.ok and b.ok, (a.status, b.status)
            assert np.abs(a.forces_world_n - b.forces_world_n).max() < 1e-3
            assert np.abs(a.states - b.states).max() < 1e-5
            fz = a.forces_world_n[..., 2][stance]
            active += int(np.sum(np.isclose(fz, 5.0) | np.isclose(fz, 60.0)))
    assert active > 0          # the bounds were active somewhere: not only unconstrained optima compared


def _rotation_zyx(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cx, sx, cy, sy, cz, sz = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_euler_zyx_inverts_the_rotation() -> None:
    for rpy in ([0.1, -0.2, 0.3], [0.0, 0.0, -3.0], [-0.4, 0.5, 2.0]):
        assert np.allclose(euler_zyx(_rotation_zyx(np.array(rpy))), rpy)


# --------------------------------------------------------------------------- contact handling


def test_late_touchdown_keeps_reaching_then_gives_in(robot: RobotParams) -> None:
    """A foot scheduled down but not touching reaches below the ground, then counts as stance."""
    sim = Simulation()
    g = GaitParams(gait="trot").resolved(robot)
    ctl = LocomotionController(robot, g, sim)
    ctl.reset(gait_start_s=0.0)
    ms = sim.reset_to_stand()
    # FL and HR start in swing; their stance begins at half a period.
    airborne = dataclasses.replace(ms, foot_contact=np.array([True, False, False, True]))
    i_td = int(round(0.5 * g.period_s / CTRL_DT_S))
    for i in range(i_td + 3):
        ctl.command(i * CTRL_DT_S, airborne, 0.0)
    assert ctl.last.phase.scheduled_stance[FL] and not ctl.last.stance[FL]
    assert ctl.last.forces_world_n[FL].tolist() == [0.0, 0.0, 0.0]
    assert ctl.last.foot_targets_world_m[FL, 2] < ctl.last.touchdown_world_m[FL, 2]
    n_late = int(round(g.late_touchdown_s / CTRL_DT_S))
    for i in range(i_td + 3, i_td + n_late + 3):
        ctl.command(i * CTRL_DT_S, airborne, 0.0)
    assert ctl.last.stance[FL]        # given in after late_touchdown_s


def test_early_touchdown_switches_to_stance(robot: RobotParams) -> None:
    sim = Simulation()
    g = GaitParams(gait="trot").resolved(robot)
    ctl = LocomotionController(robot, g, sim)
    ctl.reset(gait_start_s=0.0)
    ms = sim.reset_to_stand()
    down = dataclasses.replace(ms, foot_contact=np.ones(N_FEET, dtype=bool))
    up = dataclasses.replace(ms, foot_contact=np.array([True, False, False, True]))
    ctl.command(0.0, up, 0.0)
    assert not ctl.last.stance[FL]                     # early swing: contact is ignored
    ctl.command(0.2 * g.swing_s, down, 0.0)
    assert not ctl.last.stance[FL]
    ctl.command(0.8 * g.swing_s, down, 0.0)            # late swing and touching: stance
    assert ctl.last.stance[FL] and not ctl.last.phase.scheduled_stance[FL]
    assert ctl.last.forces_world_n[FL, 2] > 0.0


# --------------------------------------------------------------------------- closed loop


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, float], GaitRun]:
    return {(gait, speed): run_gait(Simulation(), gait, speed, DURATION_S, ramp_s=RAMP_S, stand_s=STAND_S)
            for gait, speed in CASES}


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{s}" for g, s in CASES])
def test_gait_holds_the_commanded_speed(runs: dict, case: tuple[str, float]) -> None:
    run = runs[case]
    gait, speed = case
    assert run.status == "ok", run.message
    assert run.duration_s == pytest.approx(DURATION_S, abs=CTRL_DT_S)
    starts, speeds = run.cycle_speeds()
    # Every whole cycle from the end of the ramp on, covering the 3 s hold.
    assert starts[0] == pytest.approx(STAND_S + RAMP_S)
    assert starts[-1] + run.gait.period_s >= STAND_S + RAMP_S + HOLD_S - 1e-9
    assert np.all(np.abs(speeds - speed) <= 0.10 * speed), speeds


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{s}" for g, s in CASES])
def test_gait_stays_upright_at_height_and_on_course(runs: dict, case: tuple[str, float]) -> None:
    run = runs[case]
    assert not run.trunk_contact.any()
    assert run.tilt_deg.max() < 20.0
    z = run.com_pos_m[:, 2]
    assert 0.22 < z.min() and z.max() < 0.34
    assert np.abs(run.com_pos_m[:, 1] - run.com_pos_m[0, 1]).max() < 0.05     # lateral drift, m
    yaw = np.array([euler_zyx(R)[2] for R in run.R_world_body[::25]])
    assert np.abs(yaw).max() < math.radians(5.0)
    assert not run.mpc_failed.any()
    # Torque limits: clamped commands, and rarely at the limit.
    assert np.mean(run.saturated_joints > 0) < 0.05


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{s}" for g, s in CASES])
def test_gait_contact_pattern_is_the_gait(runs: dict, case: tuple[str, float]) -> None:
    """The measured contacts of the steady part show the gait: who lands with whom."""
    run = runs[case]
    gait, _ = case
    steady = run.t_s >= STAND_S + RAMP_S
    c = run.foot_contact[steady]
    same = lambda a, b: float(np.mean(c[:, a] == c[:, b]))  # noqa: E731
    if gait == "pronk":
        assert min(same(FR, k) for k in range(N_FEET)) > 0.9
        assert np.mean(~c.any(axis=1)) > 0.25            # flight phases
    elif gait == "bound":
        assert same(FR, FL) > 0.9 and same(HR, HL) > 0.9 and same(FR, HR) < 0.3
    else:
        assert same(FR, HL) > 0.9 and same(FL, HR) > 0.9 and same(FR, FL) < 0.3
    # The controller's stance agrees with the measured contact almost always.
    assert np.mean(run.stance[steady] == c) > 0.9


def test_run_summary_and_phase_record(runs: dict) -> None:
    run = runs[("trot", 1.0)]
    s = run.summary()
    assert s["status"] == "ok" and s["cycles"] >= 12
    assert abs(s["cycle_speed_mean_mps"] - 1.0) < 0.05
    assert s["tick_median_us"] > 0 and s["real_time_factor"] > 0
    walking = run.t_s >= STAND_S
    assert np.all(run.cycle_phase[~walking] == 0.0) and np.all(run.scheduled_stance[~walking])
    assert np.all((run.cycle_phase >= 0.0) & (run.cycle_phase < 1.0))
    assert run.t_s.flags.writeable is False


@pytest.mark.parametrize("options", [dict(torque_mapping="inverse-dynamics"), dict(swing_control="joint")],
                         ids=["inverse-dynamics", "joint-swing"])
def test_alternative_leg_control_walks(robot: RobotParams, options: dict) -> None:
    run = run_gait(Simulation(), GaitParams(gait="trot", **options), 0.5, 1.5, ramp_s=0.5, robot=robot)
    assert run.status == "ok", run.message
    assert run.tilt_deg.max() < 10.0 and not run.trunk_contact.any()
    assert run.com_vel_mps[-100:, 0].mean() == pytest.approx(0.5, abs=0.1)


def test_runs_are_repeatable(robot: RobotParams) -> None:
    a = run_gait(Simulation(), "bound", 0.5, 0.8, robot=robot)
    b = run_gait(Simulation(), "bound", 0.5, 0.8, robot=robot)
    assert a.status == b.status == "ok"
    assert np.array_equal(a.com_pos_m, b.com_pos_m) and np.array_equal(a.stance, b.stance)


def test_compiled_leg_torques_equal_the_numpy_formula(robot: RobotParams) -> None:
    """The default mapping's compiled torques (kernels.gait_tick_torques: each leg's Jacobian from MuJoCo's data,
    stance ``bias - J^T f``, swing ``J^T`` of the world spring-damper) equal the numpy formulas of the other path
    to rounding, on trot ticks with feet in swing and moving; the forces of the feet in swing are zeroed."""
    from jumpcli.control import kernels

    sim = Simulation()
    ctl = LocomotionController(robot, GaitParams(gait="trot"), sim)
    ctl.reset(gait_start_s=0.0)
    sim.reset_to_stand()
    checked = 0
    for i in range(120):
        ms = sim.state()
        tau = ctl.command(i * CTRL_DT_S, ms, 0.5)
        info = ctl.last
        if not info.stance.all():
            vel_des = np.where(info.stance[:, None], 0.0, np.ones((N_FEET, 3)))
            w_world = ms.R_world_body @ ms.omega_body_radps
            reference = ctl._torques(ms, info.stance.tolist(), info.stance, info.forces_world_n,
                                     info.foot_targets_world_m, vel_des, w_world)
            compiled, forces = np.empty(12), np.empty((N_FEET, 3))
            v_trunk, trunk_pos = sim.trunk_motion_views()
            n_sat = kernels.gait_tick_torques(ctl._leg_tables, sim.joint_bias_view(), ctl._forces, info.stance,
                                              ms.foot_pos_world_m, v_trunk, trunk_pos, w_world, ms.joint_vel_radps,
                                              info.foot_targets_world_m, vel_des, ctl._kp_cart, ctl._kd_cart,
                                              sim.torque_limit_nm, forces, compiled)
            assert np.allclose(compiled, reference, rtol=1e-12, atol=1e-9), np.abs(compiled - reference).max()
            np.testing.assert_array_equal(forces, info.forces_world_n)
            assert n_sat == sim.clamp_torques(compiled)[1]
            checked += 1
        sim.step(tau)
    assert checked > 50


@pytest.mark.parametrize("robot_name", ["mini_cheetah", "go1"])
def test_the_compiled_leg_jacobians_and_stance_torques_are_mujocos_bit_for_bit(robot_name: str,
                                                                             random_robot_states) -> None:
    """The gait's compiled legs (kernels.gait_tick_torques) use MuJoCo's numbers exactly: each leg's Jacobian is
    Simulation.leg_jacobians_world's (mj_jac), and with every foot down the torques are ``bias`` less
    Simulation.foot_forces_joint_torques (mj_applyFT), on random configurations and forces with zero and large
    components."""
    from jumpcli.control import kernels

    J = np.empty((3, 3))
    tau, forces_out = np.empty(12), np.empty((N_FEET, 3))
    states = random_robot_states
    for sim in states(robot_name, 17, 200):
        t = sim.foot_jacobian_tables()
        tables = (t.cdof, t.subtree_com, t.geom_xpos, t.foot_geom, t.foot_root, t.foot_radius_m, t.leg_dofs)
        v_trunk, trunk_pos = sim.trunk_motion_views()
        rng = states.rng
        legs = sim.leg_jacobians_world()
        for k in range(N_FEET):
            kernels._leg_jacobian_into(*tables, k, J)
            np.testing.assert_array_equal(J, legs[k])
        np.testing.assert_array_equal(v_trunk, sim.qvel[:6])
        np.testing.assert_array_equal(trunk_pos, sim.data.xpos[sim.trunk_body_id])
        forces = rng.normal(size=(N_FEET, 3)) * rng.choice([0.0, 1.0, 30.0, 1e3], size=(N_FEET, 3))
        bias = sim.gravity_coriolis_torques()
        zeros = np.zeros((N_FEET, 3))
        kernels.gait_tick_torques(tables, sim.joint_bias_view(), forces, np.ones(N_FEET, dtype=bool), zeros, v_trunk,
                                  trunk_pos, np.zeros(3), np.zeros(12), zeros, zeros, np.ones(3), np.ones(3),
                                  sim.torque_limit_nm, forces_out, tau)
        np.testing.assert_array_equal(tau, bias - sim.foot_forces_joint_torques(forces))
        np.testing.assert_array_equal(forces_out, forces)
