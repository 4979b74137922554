"""Flight: the legs from liftoff to touchdown (docs/method.md section 5, "Flight").

The same for every takeoff controller. Joint PD (``flight`` gains) to a pose recomputed every tick
(:func:`flight_pose`): right after the plan's liftoff time the legs pulled in (:class:`LegRetraction`),
then the stand pose (tucked when the flight crosses higher ground) blending into the landing pose for
the attitude predicted at touchdown, with a capture step. Over at **touchdown**: the first foot contact
after liftoff while the COM comes down (or, as a guard, ``flight_max_s`` after the flight began: the
rollout ends there).
"""

from __future__ import annotations

import math

import numpy as np

from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.control.phase import Observation, PhaseEnd, smoothstep
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan import so3
from jumpcli.plan.choices import higher_boxes_crossed, landing_feet_offsets_m, landing_foot_steps_m
from jumpcli.plan.planner import Plan
from jumpcli.plan.terrain import Terrain
from jumpcli.robots.flight_legs import landing_feet_about_com
from jumpcli.robots.params import RobotParams
from jumpcli.sim.simulation import MeasuredState, Simulation

__all__ = [
    "FlightPhase",
    "LegRetraction",
    "com_in_trunk_now",
    "crosses_higher_ground",
    "flight_pose",
    "landing_feet_trunk",
    "landing_ground_z_m",
    "legs_to_clear_edges",
    "plan_com_height_stand_m",
    "planned_landing_steps_m",
    "predict_touchdown_s",
    "torque_free_turn_rate_body",
    "turns_torque_free",
]


class LegRetraction:
    """The legs' targets once the plan has lifted off: fixed at the first tick they are asked for.

    The legs of then (the joint angles seen) pulled in along their hip-to-foot lines to
    ``retract_length_m``; or, for a flight that tucks (``tucked``, (12,) joint angles), the tucked
    flight pose straight away (one swing, not two). Shared by the takeoff (its legs after the plan's
    end) and the flight (its first ``retract_s``): whichever asks first fixes them.
    """

    def __init__(self, sim: Simulation, tuning: TrackTuning, tucked: np.ndarray | None = None) -> None:
        self.sim = sim
        self.length_m = tuning.retract_length_m
        self.tucked = tucked
        self.start_tick: int | None = None      # the tick they were fixed at
        self._q: np.ndarray | None = None

    def reset(self) -> None:
        self.start_tick, self._q = None, None

    def targets(self, tick: int, state: MeasuredState) -> np.ndarray:
        """(12,) joint targets, rad (fixed at the first call, at ``tick`` from ``state``'s joint angles)."""
        if self._q is None:
            self.start_tick = tick
            self._q = self.preview(state)
        return self._q

    def preview(self, state: MeasuredState) -> np.ndarray:
        """(12,) the targets a first :meth:`targets` call would fix from ``state``, rad; the fixed ones, if fixed."""
        if self._q is not None:
            return self._q
        return (self.sim.leg_retracted(state.joint_pos_rad, self.length_m) if self.tucked is None
                else np.asarray(self.tucked, dtype=float))


def predict_touchdown_s(ms: MeasuredState, drop_m: float) -> float:
    """Time, s, until the COM comes down to ``drop_m`` below where it is now (ballistic; negative ``drop_m``:
    a height above it, reached on the way down after the apex); 0 if it never gets there or is past it."""
    vz = float(ms.com_vel_world_mps[2])
    disc = vz * vz + 2.0 * GRAVITY_MPS2 * drop_m
    if disc < 0.0:
        return 0.0
    return max((vz + math.sqrt(disc)) / GRAVITY_MPS2, 0.0)


# The torque-free flight's integration: steps of at most this much turn, rad (classical Runge-Kutta's error, measured
# on a spin about a principal axis: about 3e-9 rad of attitude per radian of turn).
TORQUE_FREE_STEP_RAD: float = 0.05


def torque_free_turn_rate_body(omega_c_body: np.ndarray, t_s: float, inertia_body_kgm2: np.ndarray) -> np.ndarray:
    """(3,) the constant body rate, rad/s, that turns the trunk in ``t_s`` as the plan's single rigid body (inertia
    ``inertia_body_kgm2`` (3, 3), body frame) turns in a torque-free flight from the whole robot's angular velocity
    ``omega_c_body`` (3,), body frame: ``R exp(rate t_s)`` is its attitude then. ``omega_c_body`` itself for
    ``t_s <= 0`` or where the integration is not finite.

    In the air the body keeps its angular momentum, not its angular velocity: spinning off a principal axis its
    rate turns round (a yaw spin that left with some roll and pitch wobbles; a flip's pitch axis, the intermediate
    one, tumbles), and a turn at the rate of now over the rest of the flight mispredicts the touchdown attitude by
    what that rate will do, which the landing legs then swing to level (:func:`jumpcli.control.kernels.
    torque_free_turn_rate`: Euler's equations and the attitude integrated together)."""
    # Copies: one signature of the kernel (numba types a read-only array apart, and loads each from its cache).
    omega = np.array(omega_c_body, dtype=float)
    if not t_s > 0.0:
        return omega
    # Imported here: numba is the tracking path's alone.
    from jumpcli.control import kernels

    rate = np.empty(3)
    status = kernels.torque_free_turn_rate(omega, float(t_s), np.array(inertia_body_kgm2, dtype=float),
                                           TORQUE_FREE_STEP_RAD, rate)
    return rate if status == kernels.OK else omega


def turns_torque_free(plan: Plan, robot: RobotParams) -> bool:
    """Whether the flight predicts the touchdown attitude by the torque-free body
    (:func:`torque_free_turn_rate_body`, the robot's ``inertia_body_kgm2``) rather than by a turn at the rate of now:
    for a plan that turns about the smallest or the largest principal axis of that inertia (a barrel roll, a spin).

    About those two a spin is stable, and the torque-free body's prediction follows the wobble a liftoff's error
    leaves: held, the rate of now tipped the predicted touchdown of a Go1's 333-degree spin by up to 95 degrees,
    and a Mini Cheetah's 720-degree roll over-rotated by 158 degrees as the legs swung to level for it. About the
    intermediate axis (a flip's pitch axis) the spin is unstable: the prediction multiplies the error of the rate
    seen by up to ``exp(4.8 T)`` over the flight's time ``T`` (under observation noise of 0.05 rad/s the bundled
    backflip and flip fell in all twelve noise cases). A plan that does not turn keeps the rate of now too: its
    rate is small and both predictions agree.
    """
    ref = plan.reference
    if ref.angle_total_rad == 0.0:
        return False
    # The principal axes in ascending order of their moments: the middle one is the intermediate axis.
    _, axes = np.linalg.eigh(np.asarray(robot.inertia_body_kgm2, dtype=float))
    nearest = int(np.argmax(np.abs(axes.T @ np.asarray(ref.axis_body, dtype=float))))
    return nearest != 1


def com_in_trunk_now(sim: Simulation, ms: MeasuredState, robot: RobotParams) -> np.ndarray:
    """(3,) the whole robot's COM in the trunk frame (trunk origin) at the measured leg pose, m.

    The feet's trunk-frame centres (forward kinematics of the measured joint angles) less their
    COM-relative positions rotated into the trunk frame, averaged over the feet. Legs swung
    sideways or forward carry the COM with them (a quarter of the mass is in the legs): landing
    feet placed about the stand pose's COM offset would be off by that shift, and by its
    height once the trunk is tilted.
    """
    centres_world = ms.foot_pos_world_m + [0.0, 0.0, robot.foot_radius_m]
    rel_trunk = (centres_world - ms.com_pos_world_m) @ ms.R_world_body
    # The mean as sum / n: np.mean's own arithmetic (the same numbers) without its per-call cost.
    return (sim.leg_forward_kinematics_body(ms.joint_pos_rad) - rel_trunk).sum(axis=0) / N_FEET


def landing_feet_trunk(ms: MeasuredState, R_td: np.ndarray, robot: RobotParams, tuning: TrackTuning,
                       landing_height: float, t_td: float, com_in_trunk_m: np.ndarray) -> np.ndarray:
    """(4, 3) foot sphere centres in the trunk frame for a touchdown with the trunk at ``R_td``.

    ``com_in_trunk_m`` (3,): where the whole robot's COM is in the trunk frame now
    (:func:`com_in_trunk_now`), the point the feet are placed about.

    The feet go in the legs' frame F (the touchdown attitude with ``flight_level_fraction`` of
    its tilt taken out), where :func:`jumpcli.robots.flight_legs.landing_feet_about_com` puts them
    with the tuning's ``landing_capture_gain``, ``landing_friction_fraction`` and
    ``landing_leg_length_m``: under the hips at ``landing_height`` below the COM along F's -z,
    shifted by the capture step of the COM's horizontal velocity at touchdown, each leg no longer
    than the landing leg length.
    """
    (r00, _, _), (r10, _, _), _ = R_td.tolist()
    R_yaw = so3.exp(np.array([0.0, 0.0, math.atan2(r10, r00)]))
    keep = 1.0 - tuning.flight_level_fraction
    # All the tilt taken out (the default), F is the heading alone: exp(0) is I and R_yaw @ I is R_yaw, exactly.
    F = R_yaw if keep == 0.0 else R_yaw @ so3.exp(keep * so3.log(R_yaw.T @ R_td))
    M = F.T @ R_td                                   # trunk-frame coordinates -> F coordinates
    hips = (robot.hip_pos_body_m @ M.T).tolist()
    stand = ((robot.foot_pos_stand_body_m * [1.0, 1.0, 0.0]) @ M.T).tolist()
    vx, vy, _ = (F.T @ ms.com_vel_world_mps).tolist()
    # The planner's landing footprint (jumpcli.plan.choices.landing_feet_offsets_m) is this same formula.
    feet = landing_feet_about_com(hips, stand, vx, vy, landing_height, tuning.landing_leg_length_m,
                                  robot.foot_radius_m, tuning.landing_capture_gain, tuning.landing_friction_fraction)
    return np.array(feet) @ M + com_in_trunk_m


def flight_pose(sim: Simulation, ms: MeasuredState, omega_c_body: np.ndarray, q_neutral: np.ndarray,
                robot: RobotParams, tuning: TrackTuning, terrain: Terrain, landing_ground_z: float,
                landing_height: float, flight_time_s: float,
                compiled: "_CompiledLandingPose | None" = None,
                landing_steps_world_m: np.ndarray | None = None,
                torque_free_inertia_kgm2: np.ndarray | None = None) -> np.ndarray:
    """(12,) joint targets in flight: from the neutral pose into the landing pose for the touchdown it sees coming.

    The legs leave ``q_neutral`` (the stand pose, the single rigid body the plan's rotation
    assumes; pulled in if the flight crosses higher ground, :func:`crosses_higher_ground`) and
    blend, smoothly in joint space, into the landing pose (:func:`landing_feet_trunk`) for the
    attitude predicted at touchdown (ballistic COM down to ``landing_height`` over
    ``landing_ground_z``; the trunk turning rigidly at the whole robot's angular velocity
    ``omega_c_body`` until then, or, given ``torque_free_inertia_kgm2`` (3, 3), as the single rigid
    body of that inertia turns in a torque-free flight from it, :func:`torque_free_turn_rate_body`:
    :func:`turns_torque_free`), arriving once ``flight_arrive_fraction`` of the planned
    flight ``flight_time_s`` (s) has passed and holding it, re-levelled every tick, from then on.
    A leg that would strike an edge (:func:`legs_to_clear_edges`: its foot over a hurdle or the
    platform a jump leaves, or low over a gap or the floor before a platform) is pulled in to a leg length
    of ``flight_edge_tuck_height_m``.

    ``compiled``: the blend into the landing pose in one compiled call (:class:`_CompiledLandingPose`, the
    flight's tick), the same formulas to rounding. ``landing_steps_world_m`` (4, 2): the plan's steps of the landing
    feet onto the landing patch (:func:`planned_landing_steps_m`; None: none).
    """
    R = ms.R_world_body
    com = ms.com_pos_world_m
    t_td = predict_touchdown_s(ms, float(com[2] - landing_ground_z - landing_height))
    # Into the landing pose by mid-flight (planned): every leg move turns the trunk by its reaction,
    # and only a move that is over well before touchdown leaves the ticks after it to re-level the
    # feet for the attitude it caused (a lateral capture step rolls the trunk by tens of degrees).
    s = smoothstep((1.0 - t_td / max(flight_time_s, 1e-3)) / tuning.flight_arrive_fraction)
    q = None
    if s <= 0.0:
        q = np.array(q_neutral, dtype=float)
    else:
        omega_td = (np.asarray(omega_c_body, dtype=float) if torque_free_inertia_kgm2 is None
                    else torque_free_turn_rate_body(omega_c_body, t_td, torque_free_inertia_kgm2))
        if compiled is not None:
            q = compiled(ms, omega_td, t_td, s)
    if q is None:
        R_td = R @ so3.exp(omega_td * t_td)
        q_land, _ = sim.leg_inverse_kinematics_body(landing_feet_trunk(ms, R_td, robot, tuning, landing_height, t_td,
                                                                       com_in_trunk_now(sim, ms, robot)))
        q = (1.0 - s) * np.asarray(q_neutral, dtype=float) + s * q_land
    if s > 0.0:
        q = knees_clear_of_edges(sim, ms, omega_c_body, q, q_neutral, s, t_td, robot, terrain, landing_ground_z)
        if landing_steps_world_m is not None:
            q = landing_feet_stepped(sim, ms, q, q_neutral, s, landing_steps_world_m)
    high = legs_to_clear_edges(ms, robot, tuning, terrain, landing_ground_z)
    if high:
        tucked = sim.leg_retracted(q, tuning.flight_edge_tuck_height_m)
        for k in high:
            q[3 * k:3 * k + 3] = tucked[3 * k:3 * k + 3]
    return q


class _CompiledLandingPose:
    """:func:`flight_pose`'s blend into the landing pose, ``(1 - s) q_neutral + s q_land``, by
    :func:`jumpcli.control.kernels.flight_landing_pose` (one call a tick instead of ~100 numpy and float
    operations): for ``flight_level_fraction`` 1 (the legs' frame the touchdown heading, the default; None
    from :meth:`make` otherwise, the numpy path then)."""

    def __init__(self, sim: Simulation, q_neutral: np.ndarray, robot: RobotParams, tuning: TrackTuning,
                 landing_height: float) -> None:
        # Imported here: numba is the tracking path's alone.
        from jumpcli.control import kernels

        self._kernel, self._ok = kernels.flight_landing_pose, kernels.OK
        self._q_neutral = np.ascontiguousarray(q_neutral, dtype=float)
        self._legs = sim.leg_geometry.per_leg_table
        self._hips = np.ascontiguousarray(robot.hip_pos_body_m, dtype=float)
        self._stand = np.ascontiguousarray(robot.foot_pos_stand_body_m, dtype=float)
        values = dict(foot_radius_m=robot.foot_radius_m, landing_height_m=landing_height, gravity_mps2=GRAVITY_MPS2)
        self._numbers = np.array([values[name] if name in values else getattr(tuning, name)
                                  for name in kernels.FLIGHT_NUMBERS], dtype=float)

    @classmethod
    def make(cls, sim: Simulation, q_neutral: np.ndarray, robot: RobotParams, tuning: TrackTuning,
             landing_height: float) -> "_CompiledLandingPose | None":
        return cls(sim, q_neutral, robot, tuning, landing_height) if tuning.flight_level_fraction == 1.0 else None

    def __call__(self, ms: MeasuredState, omega_c_body: np.ndarray, t_td: float, s: float) -> np.ndarray | None:
        """(12,) the blended joint targets; None where the attitude prediction is not finite (the numpy path)."""
        q = np.empty(12)
        status = self._kernel(ms.com_pos_world_m, ms.com_vel_world_mps, ms.R_world_body, ms.foot_pos_world_m,
                              ms.joint_pos_rad, np.asarray(omega_c_body, dtype=float), t_td, s, self._q_neutral,
                              self._legs, self._hips, self._stand, self._numbers, q)
        return q if status == self._ok else None


# How far a landing foot may be stepped along the travel to bring its knee clear of an edge, and in what steps, m.
KNEE_STEP_MAX_M: float = 0.15
KNEE_STEP_M: float = 0.01
# The instants of the rest of the flight at which the knees are checked, as fractions of it.
_KNEE_FRACTIONS: np.ndarray = np.linspace(0.0, 1.0, 8)


def knees_clear_of_edges(sim: Simulation, ms: MeasuredState, omega_c_body: np.ndarray, q: np.ndarray,
                         q_neutral: np.ndarray, s: float, t_td: float, robot: RobotParams, terrain: Terrain,
                         landing_ground_z: float) -> np.ndarray:
    """(12,) ``q`` (the flight's joint targets, ``s`` of the way from ``q_neutral`` into the landing pose) with each
    leg whose knee would come down onto an edge stepped forward along the travel until it does not.

    The knees point backwards: a hind knee trails its foot by up to a thigh's length, so coming down just
    past the edge of a platform a jump leaves, the hind feet reach the ground beyond it while their knees
    sweep down onto the edge. Over the rest of the flight (``t_td`` s: the COM ballistic, the trunk turning
    at the whole robot's angular velocity ``omega_c_body``, body frame), each knee of the landing pose must
    stay two foot radii above any ground higher than the landing ground ``landing_ground_z`` (world z, m)
    it passes over (the terrain's boxes: nothing else stands higher); a leg whose knee does not has its
    landing foot moved along the COM's horizontal velocity in :data:`KNEE_STEP_M` steps, up to
    :data:`KNEE_STEP_MAX_M`, and the least step that clears is taken (the largest tried if none does).
    Only for terrain with such ground; ``q`` itself otherwise.
    """
    tol = 0.01
    higher = [(b.min_m[0], b.max_m[0], b.min_m[1], b.max_m[1], b.top_z_m) for b in terrain.boxes
              if b.top_z_m > landing_ground_z + tol]
    if not higher:
        return q
    v = np.asarray(ms.com_vel_world_mps, dtype=float)
    speed_xy = math.hypot(float(v[0]), float(v[1]))
    if speed_xy < 1e-6 or t_td <= 0.0:
        return q
    # Imported here: numba is the tracking path's alone.
    from jumpcli.control import kernels

    q_land = (np.asarray(q, dtype=float) - (1.0 - s) * np.asarray(q_neutral, dtype=float)) / s
    R = ms.R_world_body
    com_in_trunk = com_in_trunk_now(sim, ms, robot)
    boxes = np.array(higher, dtype=float)
    omega = np.ascontiguousarray(omega_c_body, dtype=float)
    margin = 2.0 * robot.foot_radius_m

    def sweeping(knees_trunk: np.ndarray) -> np.ndarray:
        """(n_legs,) whether each knee (n_legs, 3), trunk frame, passes too low over higher ground."""
        hit = np.zeros(len(knees_trunk), dtype=bool)
        kernels.knees_sweep(ms.com_pos_world_m, v, GRAVITY_MPS2, _KNEE_FRACTIONS, float(t_td), R, omega,
                            np.ascontiguousarray(knees_trunk, dtype=float), com_in_trunk, boxes, margin, hit)
        return hit

    low = sweeping(sim.leg_knees_body(q_land))
    if not low.any():
        return q
    feet = sim.leg_forward_kinematics_body(q_land)
    along_trunk = R.T @ np.array([float(v[0]) / speed_xy, float(v[1]) / speed_xy, 0.0])
    out = np.array(q, dtype=float)
    steps = int(round(KNEE_STEP_MAX_M / KNEE_STEP_M))
    for k in np.flatnonzero(low).tolist():
        for n in range(1, steps + 1):
            moved = feet.copy()
            moved[k] += n * KNEE_STEP_M * along_trunk
            q_try, _ = sim.leg_inverse_kinematics_body(moved)
            if n == steps or not sweeping(sim.leg_knees_body(q_try)[k:k + 1])[0]:
                leg = slice(3 * k, 3 * k + 3)
                out[leg] = (1.0 - s) * np.asarray(q_neutral, dtype=float)[leg] + s * q_try[leg]
                break
    return out


def planned_landing_steps_m(plan: Plan, robot: RobotParams) -> np.ndarray | None:
    """(4, 2) the plan's steps of its landing feet onto the landing patch, world xy, m
    (:func:`jumpcli.plan.choices.landing_foot_steps_m` at the plan's target, from the landing pose for its predicted
    touchdown velocity, along its travel from the start); None where the landing pose puts every foot on it."""
    spec, target = plan.spec, plan.reference.target_com_world_m
    land_xy = np.asarray(target[:2], dtype=float)
    z_ground = landing_ground_z_m(plan)
    yaw_td = math.radians(spec.rotation.angle_deg) * float(spec.rotation.axis_body[2])
    feet = landing_feet_offsets_m(robot, yaw_td, plan.prediction.touchdown_com_vel_mps[:2], float(target[2]) - z_ground)
    steps = landing_foot_steps_m(spec, robot, land_xy, z_ground, feet, land_xy - np.asarray(plan.X[0, :2], dtype=float))
    return None if steps is None or not steps.any() else steps


def landing_feet_stepped(sim: Simulation, ms: MeasuredState, q: np.ndarray, q_neutral: np.ndarray, s: float,
                         steps_world_m: np.ndarray) -> np.ndarray:
    """(12,) ``q`` (the flight's joint targets, ``s`` of the way from ``q_neutral`` into the landing pose) with each
    landing foot moved by its step ``steps_world_m`` (4, 2), world xy, m (:func:`planned_landing_steps_m`: onto the
    landing patch, off the edge it would come down on); the legs without a step as they are."""
    q_land = (np.asarray(q, dtype=float) - (1.0 - s) * np.asarray(q_neutral, dtype=float)) / s
    feet = sim.leg_forward_kinematics_body(q_land)
    # World xy steps into the trunk frame (row vectors: v @ R is R^T v).
    feet += np.column_stack([steps_world_m, np.zeros(N_FEET)]) @ ms.R_world_body
    q_step, _ = sim.leg_inverse_kinematics_body(feet)
    out = np.array(q, dtype=float)
    for k in np.flatnonzero(np.any(steps_world_m != 0.0, axis=1)).tolist():
        leg = slice(3 * k, 3 * k + 3)
        out[leg] = (1.0 - s) * np.asarray(q_neutral, dtype=float)[leg] + s * q_step[leg]
    return out


def legs_to_clear_edges(ms: MeasuredState, robot: RobotParams, tuning: TrackTuning, terrain: Terrain,
                        landing_ground_z: float) -> list[int]:
    """The legs (indices) to pull in now so that they clear the terrain's edges on the way to the landing ground.

    A leg is pulled in when its foot is over ground it cannot land on, now or within
    ``flight_edge_lookahead_s`` of the COM's travel:
    - ground higher than the landing ground ``landing_ground_z`` (world z, m): a hurdle, the
      platform the jump leaves; whatever the foot's height;
    - ground lower than it (a gap, the floor before the platform it lands on), with the foot below
      the landing ground plus a foot's diameter: left down it would strike the gap's far wall or
      the platform's face. (Judging the knee too pulled in legs whose knee hung over a gap with
      the foot already past it: a Go1's thigh then struck the platform it jumped onto.)
    """
    tol = 0.01
    lookahead = tuning.flight_edge_lookahead_s
    vx, vy = lookahead * float(ms.com_vel_world_mps[0]), lookahead * float(ms.com_vel_world_mps[1])
    low_z = landing_ground_z + 2.0 * robot.foot_radius_m
    legs = []
    # Flat ground without gaps is 0 m high everywhere (Terrain.height_m's answer, without its 8 calls a tick).
    flat = not terrain.boxes and not terrain.gaps
    for k, (x, y, z) in enumerate(ms.foot_pos_world_m.tolist()):
        now = 0.0 if flat else terrain.height_m(x, y)
        ahead = 0.0 if flat else terrain.height_m(x + vx, y + vy)
        if max(now, ahead) > landing_ground_z + tol or (min(now, ahead) < landing_ground_z - tol and z < low_z):
            legs.append(k)
    return legs


def crosses_higher_ground(plan: Plan) -> bool:
    """Whether the plan's predicted flight passes over terrain higher than the ground it leaves or lands on
    (a hurdle, the platform it leaves or lands on): then the legs fly tucked."""
    pr, terrain = plan.prediction, plan.spec.terrain
    z_land = landing_ground_z_m(plan)
    x0, y0 = (float(v) for v in plan.X[0, :2])
    z_lo = terrain.height_m(x0, y0)
    ground = min(z_land, z_lo) if math.isfinite(z_lo) else z_land
    return bool(higher_boxes_crossed(terrain, pr.liftoff_com_pos_m, pr.touchdown_com_pos_m, ground))


def plan_com_height_stand_m(plan: Plan) -> float:
    """The standing COM height the plan's landing target assumes (target z minus the terrain there)."""
    target = plan.reference.target_com_world_m
    ground = plan.spec.terrain.height_m(float(target[0]), float(target[1]))
    return float(target[2] - ground) if math.isfinite(ground) else float(target[2])


def landing_ground_z_m(plan: Plan) -> float:
    """The height of the ground the plan lands on, world z, m (its landing target less its standing COM height)."""
    return float(plan.reference.target_com_world_m[2]) - plan_com_height_stand_m(plan)


class FlightPhase:
    """Liftoff to touchdown (a :class:`jumpcli.control.phase.Phase`; see the module docstring).

    Torques: joint PD (``flight`` gains) to :class:`LegRetraction`'s targets for ``retract_s`` from
    when they were fixed (by the takeoff after the plan's end, else at the flight's first tick),
    then to :func:`flight_pose`. Its neutral pose is the stand pose (the single rigid body the
    plan's rotation is about), pulled in when the flight crosses ground higher than the landing
    spot (:func:`crosses_higher_ground`: a hurdle, the platform it leaves).

    Over: at **touchdown**, the first tick a foot is seen in contact after the flight's liftoff (the
    first tick it sees no foot down: at once after a takeoff that ended at liftoff, later after
    one that overran) while the COM comes down; or ``flight_max_s`` after the flight began, which
    ends the rollout.
    """

    # Of the tracking view it reads the whole robot's angular velocity alone (jumpcli.control.phase).
    tracking_reads: tuple[str, ...] = ("omega",)

    def __init__(self, sim: Simulation, plan: Plan, robot: RobotParams, tuning: TrackTuning) -> None:
        dt = plan.tracking.ctrl_dt_s
        self.sim, self.robot, self.tuning = sim, robot, tuning
        self.terrain = plan.spec.terrain
        self.use_plan(plan)
        self.max_ticks = int(round(tuning.flight_max_s / dt))
        self.retract_ticks = int(round(tuning.retract_s / dt))
        self.kp, self.kd = tuning.gains("flight")
        q_neutral = np.array(sim.stand_joint_pos_rad, dtype=float)
        q_tucked = None
        if crosses_higher_ground(plan):
            q_neutral = q_tucked = sim.leg_retracted(q_neutral, tuning.flight_edge_tuck_height_m)
        self.q_neutral = q_neutral
        self.retraction = LegRetraction(sim, tuning, q_tucked)
        self.landing_ground_z = landing_ground_z_m(plan)
        self.landing_height = (plan_com_height_stand_m(plan) if tuning.landing_com_height_m is None
                               else tuning.landing_com_height_m)
        self._compiled = _CompiledLandingPose.make(sim, q_neutral, robot, tuning, self.landing_height)
        self.landing_steps_world_m = planned_landing_steps_m(plan, robot)
        self.torque_free_inertia_kgm2 = robot.inertia_body_kgm2 if turns_torque_free(plan, robot) else None
        self.start_tick = -1
        self.liftoff_tick: int | None = None
        # The ground forces the torques ask for (jumpcli.control.phase.Phase): none, in the air.
        self.foot_forces_world_n = np.zeros((N_FEET, 3))
        self.foot_forces_world_n.flags.writeable = False

    def use_plan(self, plan: Plan) -> None:
        """Fly for ``plan``'s predicted flight (:attr:`plan`): the takeoff hands over the plan it ended on
        (a takeoff that replanned, its last accepted plan; times on the takeoff's clock)."""
        self.plan = plan
        self.flight_time_s = float(plan.prediction.flight_time_s)

    def start(self, tick: int) -> None:
        self.start_tick = tick
        self.liftoff_tick = None

    def over(self, tick: int, obs: Observation) -> PhaseEnd | None:
        seen = obs.state
        if self.liftoff_tick is None and not seen.foot_contact.any():
            self.liftoff_tick = tick
        elif self.liftoff_tick is not None and seen.foot_contact.any() and seen.com_vel_world_mps[2] < 0.0:
            return PhaseEnd("touchdown")
        elif tick - self.start_tick > self.max_ticks:
            return PhaseEnd("flight_max_s", note="flight: no touchdown within flight_max_s", ends_rollout=True)
        return None

    def torques(self, tick: int, obs: Observation) -> np.ndarray:
        seen = obs.state
        r = self.retraction
        if r.start_tick is None or tick - r.start_tick < self.retract_ticks:
            q_air = r.targets(tick, seen)
        else:
            q_air = flight_pose(self.sim, seen, obs.tracking.omega_body_radps, self.q_neutral, self.robot,
                                self.tuning, self.terrain, self.landing_ground_z, self.landing_height,
                                self.flight_time_s, self._compiled, self.landing_steps_world_m,
                                self.torque_free_inertia_kgm2)
        return self.sim.joint_pd(q_air, self.kp, self.kd)
