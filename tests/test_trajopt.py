"""Every bundled motion plans, and its solution satisfies the NLP's physical constraints."""

from __future__ import annotations

import numpy as np
import pytest

from jumpcli.plan.motion import bundled_motions
from jumpcli.plan.planner import LANDING_MISS_TOL_FRACTION
from jumpcli.plan.srb import rotation_function, srb_function
from jumpcli.plan.trajopt import stance_segments

TOL_N = 1e-4   # force constraints, N
TOL_M = 1e-5   # positions, m

MOTIONS = sorted(bundled_motions())


@pytest.mark.parametrize("name", MOTIONS)
def test_bundled_motion_plans(name, bundled_plans):
    """The motion plans: the solver converges and the predicted landing is near the target (within 5 cm from a
    stand; a running jump's nominal plan within the planner's own tolerance, LANDING_MISS_TOL_FRACTION of the jump:
    the plan `track` follows is re-planned from the measured run-up; the bound's lands 5 % short, level)."""
    plan = bundled_plans[name]
    assert plan.stats.success, plan.stats.status
    miss = np.linalg.norm(plan.prediction.touchdown_com_pos_m[:2] - plan.target_landing_m[:2])
    length = np.linalg.norm(plan.target_landing_m[:2] - plan.X[0, :2])
    assert miss < (LANDING_MISS_TOL_FRACTION * length if plan.spec.is_running else 0.05)
    assert abs(plan.prediction.rotation_deg - plan.spec.rotation.angle_deg) < 5.0


@pytest.mark.parametrize("name", MOTIONS)
def test_friction_and_force_bounds(name, bundled_plans):
    """Every force is inside the friction pyramid and 0 <= f_z <= f_max; swing feet carry no force."""
    plan = bundled_plans[name]
    f = plan.forces_n
    mu, f_max = plan.spec.physics.mu, plan.spec.physics.f_max_n
    down = plan.reference.contacts
    assert np.all(f[..., 2] >= -TOL_N) and np.all(f[..., 2] <= f_max + TOL_N)
    assert np.all(np.abs(f[..., 0]) <= mu * f[..., 2] + TOL_N)
    assert np.all(np.abs(f[..., 1]) <= mu * f[..., 2] + TOL_N)
    assert np.all(f[~down] == 0.0)


@pytest.mark.parametrize("name", MOTIONS)
def test_reach_and_stationary_feet(name, bundled_plans, robot):
    """Stance feet stay put on the terrain, within leg reach of their hips at both ends of each interval."""
    plan = bundled_plans[name]
    R_of = rotation_function(plan.reference.euler_seq)
    down = plan.reference.contacts
    for seg in stance_segments(down):
        feet = plan.feet_m[seg.k_start:seg.k_end, seg.foot]
        assert np.ptp(feet, axis=0).max() < TOL_M, "foot moved during its stance"
        foot = feet[0]
        assert abs(plan.spec.terrain.height_m(foot[0], foot[1]) - foot[2]) < TOL_M, "foot off the terrain"
        for k in range(seg.k_start, seg.k_end + 1):
            x = plan.X[k]
            hip = x[0:3] + np.asarray(R_of(x[3:6])) @ robot.hip_pos_body_m[seg.foot]
            assert np.linalg.norm(foot - hip) <= robot.leg_reach_max_m[seg.foot] + TOL_M


@pytest.mark.parametrize("name", MOTIONS)
def test_solution_obeys_the_srb_step(name, bundled_plans, robot):
    """Consecutive knots follow the SRB model one interval on: the COM exactly under the interval's constant
    force (p + dt v + dt^2/2 a), the attitude and angular velocity by a forward-Euler step; hips above the floor."""
    plan = bundled_plans[name]
    fn = srb_function(robot.mass_kg, robot.inertia_body_kgm2, plan.reference.euler_seq)
    dt = plan.spec.takeoff.dt_s
    for k in range(plan.spec.takeoff.intervals):
        xdot = np.asarray(fn(plan.X[k], plan.feet_m[k].ravel(), plan.forces_n[k].ravel())).ravel()
        expected = plan.X[k] + dt * xdot
        expected[0:3] += 0.5 * dt * dt * xdot[6:9]
        # fatrop stops at a primal residual of ~1e-6 (tol 1e-4 on its unscaled KKT error).
        np.testing.assert_allclose(plan.X[k + 1], expected, atol=1e-5)
    z_floor = plan.reference.feet0_world_m[:, 2].min() + robot.min_hip_height_m - robot.hip_pos_body_m[:, 2].mean()
    assert plan.X[:, 2].min() >= z_floor - TOL_M


@pytest.mark.parametrize("name", MOTIONS)
def test_riccati_matrices_are_finite_symmetric_psd(name, bundled_plans):
    """P(t) of every plan is finite, symmetric and positive semidefinite at every 500 Hz sample."""
    P = bundled_plans[name].tracking.P
    assert np.all(np.isfinite(P))
    np.testing.assert_allclose(P, np.swapaxes(P, 1, 2), atol=1e-9)
    eig_min = np.linalg.eigvalsh(P).min(axis=1)
    assert np.all(eig_min >= -1e-6 * np.abs(P).max())


# IPOPT's tolerance where it gives the optimum fatrop's stop is compared with (test_fatrop_and_ipopt_agree).
IPOPT_OPTIMUM_TOL = 1e-8


@pytest.mark.parametrize("name", MOTIONS)
def test_fatrop_and_ipopt_agree(name, robot, monkeypatch):
    """The structure-exploiting solver (fatrop) and IPOPT reach the same optimum on every bundled motion: the same
    liftoff state, and objectives as close as fatrop's stop lets them be. IPOPT is solved to IPOPT_OPTIMUM_TOL, for
    the optimum itself. fatrop stops (its ``tol`` on unscaled residuals) with each inequality bound's
    complementarity s_i z_i within ``tol``; near the optimum a point's objective exceeds the optimum's by the sum of
    those products (the interior point's duality gap), so fatrop's by at most m tol over the m inequality bounds
    its solve holds. (Not a relative bound: where the reference is nearly flyable the objective is small,
    platform_jump's 0.15, and fatrop's stop 1.1e-3 above IPOPT's is 0.7 % of it.)"""
    from jumpcli.plan import trajopt
    from jumpcli.plan.choices import resolve
    from jumpcli.plan.motion import load_motion
    from jumpcli.plan.reference import build_reference

    spec = resolve(load_motion(bundled_motions()[name]), robot)[0]
    ref = build_reference(spec, robot)
    key = (spec.takeoff.intervals, spec.takeoff.dt_s, ref.contacts.astype(bool).tobytes(), ref.euler_seq,
           spec.weights, robot, "fatrop", trajopt.DEFAULT_MAX_ITER)
    prob, bounds = trajopt._problem(*key), []
    for attr in ("solver", "warm_solver"):
        def recorded(built=getattr(prob, attr), **kwargs):
            bounds.append([np.asarray(kwargs[k], dtype=float).ravel() for k in ("lbx", "ubx", "lbg", "ubg")])
            return built(**kwargs)
        recorded.stats, recorded.get_function = getattr(prob, attr).stats, getattr(prob, attr).get_function
        monkeypatch.setattr(prob, attr, recorded)
    a = trajopt.solve_takeoff(spec, ref, robot, solver="fatrop")
    monkeypatch.undo()

    def to_optimum(solver, max_iter, remaining=False, warm=False):
        opts = solver_options(solver, max_iter, remaining, warm)
        if solver == "ipopt":
            opts.update({"ipopt.tol": IPOPT_OPTIMUM_TOL, "ipopt.acceptable_tol": IPOPT_OPTIMUM_TOL})
        return opts

    solver_options = trajopt.solver_options
    monkeypatch.setattr(trajopt, "solver_options", to_optimum)
    monkeypatch.setattr(trajopt, "_problem", trajopt._Problem)       # built here, not kept for other tests
    b = trajopt.solve_takeoff(spec, ref, robot, solver="ipopt")
    assert a.success and b.success, (a.status, b.status)
    m = max(sum(int(np.sum(np.isfinite(lo) & (lo < hi)) + np.sum(np.isfinite(hi) & (lo < hi)))
                for lo, hi in ((lbx, ubx), (lbg, ubg))) for lbx, ubx, lbg, ubg in bounds)
    tol = solver_options("fatrop", trajopt.DEFAULT_MAX_ITER)["fatrop"]["tol"]
    assert abs(a.objective - b.objective) <= m * tol, (a.objective, b.objective, m)
    np.testing.assert_allclose(a.X[-1], b.X[-1], atol=5e-3)


def _built(name, robot):
    """The built NLP of bundled motion ``name``, its spec and nominal reference."""
    from jumpcli.plan.choices import resolve
    from jumpcli.plan.motion import load_motion
    from jumpcli.plan.reference import build_reference
    from jumpcli.plan.trajopt import DEFAULT_MAX_ITER, _problem

    spec = resolve(load_motion(bundled_motions()[name]), robot)[0]
    ref = build_reference(spec, robot)
    prob = _problem(spec.takeoff.intervals, spec.takeoff.dt_s, ref.contacts.astype(bool).tobytes(), ref.euler_seq,
                    spec.weights, robot, "fatrop", DEFAULT_MAX_ITER)
    return prob, spec, ref


def test_stages_carry_a_foothold_only_while_its_stance_needs_it(robot):
    """fatrop's cost grows with the stage size: a free foothold is a control where its stance starts and
    a state only up to the knot its stance ends; the flight before the first touchdown has no variables."""
    from jumpcli.plan.trajopt import solve_takeoff

    prob, spec, ref = _built("trot_gap", robot)   # FR, HL down from t = 0; FL, HR land at interval 8
    assert prob.k_s == 0
    assert solve_takeoff(spec, ref, robot, solver="fatrop").success
    nx = prob.solver.stats()["nx"]
    assert nx[1:9] == [13] * 8 and nx[9:] == [17] * 8, nx
    prob, spec, ref = _built("pronk_jump", robot)  # four intervals of flight, then all four feet land
    assert prob.k_s == 4 and ("z", 4) not in prob.var_index and ("z", 5) in prob.var_index


def test_a_pitch_flip_starts_from_heights_within_reach(robot):
    """A static pitch flip's first guess lifts off at the height its legs reach (its reference lifts off above it),
    from the measured start, scaled from the reference's rise; its feet at that liftoff are at full reach at most.
    A barrel roll's reference, above its reach too, and a forward jump's keep the reference's heights."""
    prob, spec, ref = _built("backflip", robot)
    z = prob._flip_height_guess(ref)
    z_reach = prob._reach_height_m(ref)
    assert z is not None and ref.x_ref[-1, 2] > z_reach
    assert z[0] == ref.x0[2] and z[-1] == pytest.approx(z_reach, abs=1e-12)
    hips = np.array([ref.x_ref[-1, 0], ref.x_ref[-1, 1], z[-1]]) + robot.hip_pos_body_m   # heading 0
    assert np.allclose(ref.R_ref[0], np.eye(3))
    reach = np.linalg.norm(ref.feet0_world_m - hips, axis=1)
    assert np.max(reach - robot.leg_reach_max_m) == pytest.approx(0.0, abs=1e-9)
    moved = np.abs(ref.x_ref[:, 2] - ref.x0[2]) > 1e-6
    rise = (z[moved] - ref.x0[2]) / (ref.x_ref[moved, 2] - ref.x0[2])
    assert np.allclose(rise, rise[-1])
    for name in ("barrel_roll", "forward_jump"):
        prob, spec, ref = _built(name, robot)
        assert prob._flip_height_guess(ref) is None


@pytest.mark.parametrize("name", ["spin180", "pronk_jump"])
def test_force_guess_gives_the_reference_wrench(name, robot):
    """The initial forces keep the reference's net force and add the torque its rotation needs."""
    prob, spec, ref = _built(name, robot)
    seg_pos, foot_xy = np.zeros((3, len(prob.segments))), {}
    for s_idx, seg in enumerate(prob.segments):
        if seg.fixed:
            seg_pos[:, s_idx] = ref.feet0_world_m[seg.foot]
        else:
            fx, fy, _ = ref.feet_ref_world_m[(seg.k_start + seg.k_end - 1) // 2, seg.foot]
            seg_pos[:, s_idx] = (fx, fy, spec.terrain.foothold_region(float(fx), float(fy))[0])
            foot_xy[s_idx] = (float(fx), float(fy))
    F = prob._force_guess(ref, spec, seg_pos, foot_xy)
    I = robot.inertia_body_kgm2
    f_max = spec.physics.f_max_n
    checked = 0
    for k in np.flatnonzero(ref.contacts.sum(axis=1) >= 3):
        down = np.flatnonzero(ref.contacts[k])
        if not np.all((F[k, down, 2] > 0.05 * f_max + 1e-9) & (F[k, down, 2] < 0.95 * f_max - 1e-9)):
            continue  # a normal force at the guess's bounds (documented): the wrench cannot be kept there
        checked += 1
        x, w = ref.x_ref[k], ref.x_ref[k, 9:12]
        tau = ref.R_ref[k] @ (I @ ((ref.x_ref[k + 1, 9:12] - w) / spec.takeoff.dt_s) + np.cross(w, I @ w))
        feet = [seg_pos[:, prob._seg_of[(k, int(i))]].copy() for i in down]
        for foot, i in zip(feet, down):
            if not prob.segments[prob._seg_of[(k, int(i))]].fixed:
                foot[:2] = foot_xy[prob._seg_of[(k, int(i))]]
        np.testing.assert_allclose(F[k, down].sum(axis=0), ref.f_ref_world_n[k].sum(axis=0), atol=1e-9)
        np.testing.assert_allclose(sum(np.cross(f - x[:3], F[k, i]) for f, i in zip(feet, down)), tau, atol=1e-9)
    assert checked >= 5
    assert np.all(F[..., 2] >= 0.0) and np.all(F[..., 2] <= spec.physics.f_max_n)


@pytest.mark.parametrize("name", MOTIONS)
def test_the_plan_lands_level_off_its_rotation_axis(name, bundled_plans):
    """A motion without a rotation is predicted to touch down (the planner's torque-free flight from the liftoff
    state) within 5 deg of level: the bound's takeoff, whose hind legs run out of reach, once planned a landing
    27 deg nose-up. (A flip's prediction drifts off its axis by the trunk's products of inertia, which the NLP's
    held angular velocity leaves out: the barrel roll's by 12 deg.)"""
    from jumpcli.plan import so3
    plan = bundled_plans[name]
    if plan.spec.rotation.angle_deg != 0.0:
        pytest.skip("a rotating motion")
    ref = plan.reference
    R0 = np.asarray(ref.R_ref[0])
    target = so3.rot_z(np.arctan2(R0[1, 0], R0[0, 0])) @ so3.rotation_about_axis(ref.axis_body, ref.angle_total_rad)
    err = so3.log(target.T @ plan.prediction.touchdown_R)
    off_axis = err - np.dot(err, ref.axis_body) * ref.axis_body
    assert np.degrees(np.linalg.norm(off_axis)) < 5.0


def test_a_plan_does_not_depend_on_what_the_process_planned_before():
    """A pronk onto a platform planned before and after a pronk over open ground (one built NLP serves both) gets
    the same solution bit for bit: fatrop once restarted with its default options when the set of bounded
    footholds changed between solves, and stalled for 1000 iterations on the platform jump."""
    from jumpcli.plan.motion import motion_from_text
    from jumpcli.plan.planner import plan_motion
    from jumpcli.plan.trajopt import _problem, clear_cache

    onto_platform = motion_from_text(
        "name: pronk_platform\ngait: pronk\ninitial: {speed: 1.23}\n"
        "obstacle: {kind: platform, distance: 3.2, height: 0.08}\nlanding: {target: [1.34, 0.0]}\n", "pronk_platform")
    open_ground = motion_from_text(bundled_motions()["pronk_jump"].read_text(), "pronk_jump")
    clear_cache()
    first = plan_motion(onto_platform)
    plan_motion(open_ground)
    again = plan_motion(onto_platform)
    assert _problem.cache_info().misses == 1          # one built NLP solved all three
    assert first.stats.solver == again.stats.solver == "fatrop"
    assert first.stats.iterations == again.stats.iterations
    np.testing.assert_array_equal(first.X, again.X)
    np.testing.assert_array_equal(first.forces_n, again.forces_n)


def test_a_solve_stopped_at_the_acceptable_level_is_the_strict_optimum(robot):
    """bound_platform's solve crawls near its optimum (dual infeasibility 1-3e-4 under Hessian regularisation): fatrop
    stops it once 15 iterations in a row are within 1e-3 (its acceptable level), a success once the point is checked to
    meet that level, at the optimum the strict tolerance (1e-4) reaches ~70 iterations later."""
    import casadi as ca

    from jumpcli.plan.trajopt import solver_options

    prob, spec, ref = _built("bound_platform", robot)
    # The footholds the reference guesses, held (foothold_guess given): the knee check would guess them again from
    # each solution, each stop then solving a problem of its own.
    accepted = prob.solve(ref, spec, foothold_guess={})
    built = prob.solver, prob.warm_solver

    def strict_solver(warm: bool) -> ca.Function:
        # The same solver without the acceptable stop (for the re-poses' warm solves too: their own solver).
        opts = solver_options("fatrop", prob.solver.stats().get("iter_count", 0) + 300, warm=warm)
        for key in ("tol_acceptable", "acceptable_iter"):
            del opts["fatrop"][key]
        opts["equality"] = [bool(k == "dynamics") for k in prob.g_kind_arr]
        return ca.nlpsol("strict", "fatrop", built[0].oracle(), opts)

    try:
        prob.solver, prob.warm_solver = strict_solver(False), strict_solver(True)
        strict = prob.solve(ref, spec, foothold_guess={})
    finally:
        prob.solver, prob.warm_solver = built
    assert accepted.success and strict.success and strict.status == "Solve_Succeeded"
    assert accepted.iterations < strict.iterations
    assert abs(accepted.objective - strict.objective) <= 1e-5 * abs(strict.objective)
    np.testing.assert_allclose(accepted.forces_world_n, strict.forces_world_n, atol=0.5)
    np.testing.assert_allclose(accepted.X, strict.X, atol=5e-3)


def test_a_solve_stopped_by_the_iteration_cap_is_no_success(robot):
    """fatrop answers the same code for its iteration cap as for an acceptable stop: a solve cut off far from the
    optimum (5 iterations of forward_jump's 8) is not taken for converged."""
    from jumpcli.plan.choices import resolve
    from jumpcli.plan.motion import load_motion
    from jumpcli.plan.reference import build_reference
    from jumpcli.plan.trajopt import _problem

    spec = resolve(load_motion(bundled_motions()["forward_jump"]), robot)[0]
    ref = build_reference(spec, robot)
    prob = _problem(spec.takeoff.intervals, spec.takeoff.dt_s, ref.contacts.astype(bool).tobytes(), ref.euler_seq,
                    spec.weights, robot, "fatrop", 5)
    built, calls = prob.solver, []

    def recorded(**kwargs):
        calls.append((kwargs, built(**kwargs)))
        return calls[-1][1]

    try:
        prob.solver = recorded
        prob.solver.stats, prob.solver.get_function = built.stats, built.get_function
        sol = prob.solve(ref, spec)
        assert built.stats()["return_status"] == 1
        assert not sol.success and sol.status == "fatrop return code 1"
        # Nor within the cap: the point itself is read (its KKT conditions are far from met).
        kwargs, out = calls[-1]
        # (solve hands the solver p as a list and the bounds as matrices: read back as arrays, as solve keeps them.)
        p, lbx, ubx = (np.asarray(kwargs[k], dtype=float).ravel() for k in ("p", "lbx", "ubx"))
        assert not prob._converged({"success": False, "return_status": 1, "iter_count": 1}, out, p, lbx, ubx)
    finally:
        prob.solver = built


def test_the_lean_bound_sees_the_trunk_turned_ahead_by_its_yaw_lag():
    """With the feet planted, the trunk of a spin turns ahead of the NLP's attitude by its forward-Euler lag
    (``attitude_lag_rad`` of the yaw rate) and carries its front and hind hips sideways opposite ways over the feet:
    the legs' leans, and the abduction rows, are taken in that turned frame (a Go1's 188 deg spin's front legs
    reached their stops 10 deg beyond what the plan's attitude made of their lean, and the pair lifted off early).
    At rest the rows are the ones the plan's attitude gives."""
    from jumpcli.plan.trajopt import abduction_excess_rad
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params
    go1 = robot_params(resolve_robot("go1"))
    K = 4
    contacts = np.ones((K, 4), dtype=bool)
    feet = np.broadcast_to(go1.foot_pos_stand_body_m + [0.0, 0.0, go1.com_height_stand_m], (K, 4, 3)).copy()
    X = np.zeros((K + 1, 12))
    X[:, 2] = go1.com_height_stand_m
    still = abduction_excess_rad(X, feet, contacts, "zyx", go1, np.full(K, 0.02))
    X[1:, 11] = np.linspace(3.0, 12.0, K)           # spinning up, the attitude not yet turned
    spinning = abduction_excess_rad(X, feet, contacts, "zyx", go1, np.full(K, 0.02))
    lag = 0.5 * 0.02 * 12.0
    assert spinning > still + 0.5 * lag            # the hips carried sideways by the lag lean the legs


def test_the_lean_rows_keep_a_tenth_of_the_abduction_travel_in_reserve():
    """The lean rows bound a Go1's modelled abduction turn a tenth of its travel inside the joint's range (the
    first-order model's turn was 2-4 deg short of the tracked joints' at the liftoff of its spins and rolls with
    travel, which planned onto the whole range reached the stops): a shared lean that turns the joints 95 % of the
    way to their stops breaks them, one that turns them 85 % of the way does not."""
    from jumpcli.plan.trajopt import _abduction_rows, _abduction_turns
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params
    go1 = robot_params(resolve_robot("go1"))
    _, travel = go1.stance_abduction_model
    feet = [0, 1, 2, 3]
    per_lean = np.array(_abduction_turns(feet, [1.0] * 4, go1))          # the turns of a shared lean of 1 rad
    full = float(np.min(travel[:, 1] / per_lean))                      # the lean that takes the first to its stop
    assert np.max(_abduction_rows(feet, [0.95 * full] * 4, go1)) > 0.0
    assert np.max(_abduction_rows(feet, [0.85 * full] * 4, go1)) < 0.0


def test_the_abduction_excess_is_the_largest_lean_row_knot_by_knot():
    """abduction_excess_rad (every knot's legs at once) is the largest of the ``lean`` rows _abduction_rows gives
    knot by knot on plain floats (_reach_knots' legs, _trunk_lean, _body_roll, attitude_lag_rad), to rounding: a
    Go1 (which has the trunk-roll model) on a stand's and a bound's schedules, random states, footholds and
    intervals."""
    import math

    from jumpcli.plan.srb import rotation_matrices
    from jumpcli.plan.trajopt import (_abduction_rows, _body_roll, _reach_knots, _trunk_lean, abduction_excess_rad,
                                      attitude_lag_rad)
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params
    go1 = robot_params(resolve_robot("go1"))
    rng = np.random.default_rng(3)
    K = 10
    bound = np.zeros((K, 4), dtype=bool)
    bound[:6, 2:] = True
    bound[3:, :2] = True
    for contacts in (np.ones((K, 4), dtype=bool), bound):
        for seq in ("zyx", "yxz", "xyz"):
            X = np.zeros((K + 1, 12))
            X[:, 0:3] = [0.0, 0.0, go1.com_height_stand_m] + rng.normal(0.0, 0.03, (K + 1, 3))
            X[:, 3:6] = rng.normal(0.0, 0.3, (K + 1, 3))
            X[:, 9:12] = rng.normal(0.0, 4.0, (K + 1, 3))
            feet = (go1.foot_pos_stand_body_m + rng.normal(0.0, 0.03, (K, 4, 3))) * [1.0, 1.0, 0.0]
            dt = rng.uniform(0.01, 0.03, K)
            R = rotation_matrices(seq, X[:, 3:6])
            want = -math.inf
            for j, legs in _reach_knots(contacts):
                h = float(dt[max(j - 1, 0)])
                yaw_lag = attitude_lag_rad(float(X[j, 11]), float(X[0, 11]), h)
                leans = [_trunk_lean((feet[k, i] - X[j, 0:3]) @ R[j], go1.hip_pos_body_m[i], yaw_lag) for i, k in legs]
                rows = _abduction_rows([i for i, _ in legs], leans, go1, _body_roll(R[j]),
                                       attitude_lag_rad(float(X[j, 9]), float(X[0, 9]), h))
                want = max(want, float(np.max(rows)))
            assert abduction_excess_rad(X, feet, contacts, seq, go1, dt) == pytest.approx(want, abs=1e-12)


def test_a_front_flip_keeps_the_hips_its_pitch_lifts_short_of_full_reach():
    """A Go1 front flip in place: the tracked trunk runs ahead of the plan's attitude (forward Euler's lag and the
    extending legs' thighs turning against the spin) and lifts the hind hips, so hind legs planned to push at full
    reach up to liftoff left the ground 12 ms early and the flip fell. At the plan's liftoff the hind legs (hips the
    pitch lifts) stay short of l_max by the lift of FLIP_REACH_INTERVALS intervals' turn at the reference's liftoff
    pitch rate; the front legs (hips it lowers) keep l_max. A backflip (its thighs turn with the spin, knees pointing
    backwards on both robots) and a jump without rotation keep l_max for every leg."""
    from jumpcli.plan.choices import resolve
    from jumpcli.plan.motion import motion_from_text
    from jumpcli.plan.planner import plan_motion
    from jumpcli.plan.reference import build_reference
    from jumpcli.plan.srb import rotation_matrices
    from jumpcli.plan.trajopt import flip_reach_lift_m
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params
    desc = resolve_robot("go1")
    go1 = robot_params(desc)
    plan = plan_motion(motion_from_text("name: ff\nrotation: {axis: pitch, angle_deg: 360}", robot=desc), go1)
    lift = flip_reach_lift_m(plan.reference, go1)
    hind = go1.hip_pos_body_m[:, 0] < 0.0
    assert np.all(lift[~hind] == 0.0) and lift[hind].min() > 0.03
    R = rotation_matrices(plan.reference.euler_seq, plan.X[-1:, 3:6])[0]
    legs = np.linalg.norm(plan.feet_m[-1] - plan.X[-1, 0:3] - go1.hip_pos_body_m @ R.T, axis=1)
    assert np.all(legs[hind] <= go1.leg_reach_max_m[hind] - lift[hind] + 1e-4)
    for text in ("name: bf\nrotation: {axis: pitch, angle_deg: -360}", "name: j\nlanding: {target: [0.3, 0]}"):
        spec = resolve(motion_from_text(text, robot=desc), go1)[0]
        assert np.all(flip_reach_lift_m(build_reference(spec, go1), go1) == 0.0)


def test_a_front_flip_spinning_up_faster_than_its_reference_has_its_reach_rows_posed_again_there():
    """A Go1 front flip in place at reference.gamma 0.95 spins up faster than its reference (8 rad/s at liftoff
    against 6.1), and its trunk leads by as much more: the reach rows posed at the reference's rate left its hind
    legs 0.308 m long at liftoff and it fell. Posed again at the first solution's rate, the hind legs stay short of
    l_max by more than the reference's rate asks, by at least 5 mm."""
    from jumpcli.plan.motion import motion_from_text
    from jumpcli.plan.planner import plan_motion
    from jumpcli.plan.srb import rotation_matrices
    from jumpcli.plan.trajopt import flip_reach_lift_m
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params
    desc = resolve_robot("go1")
    go1 = robot_params(desc)
    text = "name: ff\nrotation: {axis: pitch, angle_deg: 360, onset: 0}\nreference: {gamma: 0.95}"
    plan = plan_motion(motion_from_text(text, robot=desc), go1)
    ref = plan.reference
    assert plan.X[-1, 10] > 1.2 * ref.x_ref[-1, 10] > 0.0
    hind = go1.hip_pos_body_m[:, 0] < 0.0
    R = rotation_matrices(ref.euler_seq, plan.X[-1:, 3:6])[0]
    legs = np.linalg.norm(plan.feet_m[-1] - plan.X[-1, 0:3] - go1.hip_pos_body_m @ R.T, axis=1)
    posed_at_reference = go1.leg_reach_max_m - flip_reach_lift_m(ref, go1)
    assert np.all(legs[hind] <= posed_at_reference[hind] - 0.005)
