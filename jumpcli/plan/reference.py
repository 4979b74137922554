"""Reference trajectory from a landing target (docs/method.md sec. 2, paper Sec. III-A).

Vertical reference acceleration (our concrete form of the paper's illegible eq. 15):

    a_z(t_k) = (beta + gamma * t_k / T) * sum_i phi_i(t_k) f_max,i / m     if any foot is down
    a_z(t_k) = -g                                                         in a flight interval

the net COM acceleration (gravity included). With beta < 0 the robot first sinks
a little, then pushes harder and harder until liftoff at T, as a jumping animal
does; the push scales with how many feet are down and with their force bound. For
the paper's beta = -0.1, gamma = 0.45, four feet at 140 N, 8.9 kg and T = 0.24 s
this gives a liftoff vertical speed of about 1.9 m/s, about 9 cm of rise during
takeoff and a flight of about 0.4 s.

Everything is integrated with the same forward-Euler steps as the NLP, so the
reference is dynamically consistent with the planner's discretisation and the
flight parabola from the reference liftoff state lands exactly on the target:

    flight time    z_TD = z_LO + v_z,LO dT - g dT^2 / 2     (positive root)
    horizontal     p_xy,TD = p_xy,LO + v_xy,LO dT, with constant a_xy in takeoff
    rotation       theta_total = theta_LO + w_LO dT, with constant alpha in takeoff
                   from ``rotation.onset`` x T on (0: the whole takeoff, eq. 16)

Within the legs' reach (ours). The push is integrated without the legs: from a stand its
liftoff can lie further from the feet than a leg reaches (platform_jump's 0.11 m higher than
its optimised takeoff's). A motion without a spin then lifts off where
:func:`liftoff_within_reach` puts it (on the least ``l_max`` of the feet's point under the
COM, nearest the authored liftoff in direction, at its vertical speed, horizontally as fast
as the shorter flight needs to land on the target), and its push is re-shaped to end there
(:func:`_push_to_liftoff`): beta and gamma solved for that liftoff height and vertical speed,
the horizontal acceleration a ramp ``a0 + a1 t / T`` for its position and speed. The cost then
tracks a takeoff the legs can fly: its reach rows no longer take the solver's first steps
short (gap_jump and platform_jump 11 -> 9 iterations) and gap and platform jumps land 5-15 mm
nearer their targets. A spin keeps the motion's own reference: its liftoff rate is the one
:mod:`jumpcli.plan.choices` keeps within what the landing stops, for the authored flight, and
over the shorter one the same angle needs a faster spin (a backflip's 8.16 rad/s would become
8.43, beyond the 8.21 its landing stops). A re-shaped push that the force checks refuse also
leaves the motion's own.

A running takeoff that lifts off from all four feet (a pronk's) does the same about the footholds
of its last stance (:func:`_running_liftoff_within_reach`): those the NLP is given, the level hips'
(x, y) at the middle of each foot's stance under the motion's own push. Its liftoff is pulled onto
the least ``l_max`` from their mean towards the hips' mean and flies the motion's own flight time to
the target (the flight its push was chosen for); they are that stance's reference footholds from
its middle on (the NLP's guess reads that knot's; the touchdown's stays under the hips).
The push alone lifts off up to 0.22 m beyond that reach (the bundled pronk from its trigger state
on the Mini Cheetah: 0.51 m high against 0.30). With it, the nominal plans of runs4's 21 pronks come
down 0-6 mm from their targets instead of 14-32 mm short, in fewer iterations (means, Mini Cheetah
12.3 -> 8.7, Go1 13.2 -> 12.2), and the tracked jumps land nearer (VBOC, mean landing error: Mini
Cheetah 2.28 -> 0.32 %, Go1 3.91 -> 2.16 %, every one landing; three Go1 pronks onto platforms land
2-4 cm shorter than before while their plans come down on the target).

A liftoff from two feet (trot, bound) keeps the motion's own push. Brought within those feet's reach
(the same rule), the trots' plans came down on their targets too, but the tracked trots landed 6-9 cm
beyond them (trot_gap 0.8 -> 4.8 %: from the motion's own push its plan comes down 6 cm short and the
tracked jump near the target); the trots over the hurdle, their footholds moved back by the knee rule
(:mod:`jumpcli.plan.trajopt`), came down on the hurdle on the Go1; and the torque re-poses stayed: the
trot's first solution needed 1.25 of a hind knee's limit with the reference within 1-5 cm of it at
every knot, and a bound's trunk pitches 0.26-0.40 rad nose-up by liftoff, which a level reference
leaves out.

Reference forces: f_i = phi_i / Phi * m (a - g). Reference feet: under the hips (a last stance whose
liftoff was brought within its reach: the footholds it was brought within reach of).

Start state. Without one the takeoff starts at rest (or at ``initial.speed``), level,
at the motion's nominal start with the feet under the hips. A running jump plans from a
:class:`StartState` instead: COM position and velocity, trunk rotation and body angular
velocity and the stance feet's footholds, all in the world frame (the simulator's). The
reference then integrates from that COM position and velocity; its rotation stays the
level one about the motion's axis (the cost pulls the measured attitude back to it), and
the NLP's fixed initial state is the measured one. A running jump's touchdown point is
fixed in the world by its obstacle, not relative to the start, and the reference
footholds of its later stance phases are kept on the run-up's side of the obstacle
(:data:`RUN_UP_EDGE_MARGIN_M` short of its near edge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from jumpcli.constants import GRAVITY_MPS2, GRAVITY_WORLD_MPS2, N_FEET
from jumpcli.errors import InfeasibleError
from jumpcli.plan.euler import euler_from_rotation, sequence_for_axis, unwrap_euler
from jumpcli.plan.motion import MotionSpec
from jumpcli.robots.params import RobotParams
from jumpcli.plan.so3 import exp as so3_exp

# A static jump starts crouched (by the robot's crouch_depth_m, a fifth of its leg: 8 cm for the Mini
# Cheetah): the planner's leg-reach bound leaves only a few centimetres of push from the standing
# height, and the reference needs ~10 cm.
# A running takeoff's footholds stay this far short of the obstacle's near edge (foot sphere radius + slack).
RUN_UP_EDGE_MARGIN_M: float = 0.04


@dataclass(frozen=True, eq=False)
class StartState:
    """The state a takeoff starts from, world frame (measured, or predicted from measurements).

    Attributes:
        com_pos_m: (3,) whole-robot COM, m.
        R_world_body: (3, 3) trunk rotation, body to world.
        com_vel_mps: (3,) COM velocity, m/s.
        omega_body_radps: (3,) trunk angular velocity, body frame, rad/s.
        feet_m: (4, 3) foot contact points, m; the planner reads those of the feet in stance
            at the start of takeoff (their z is taken from the terrain under them).
    """

    com_pos_m: np.ndarray
    R_world_body: np.ndarray
    com_vel_mps: np.ndarray
    omega_body_radps: np.ndarray
    feet_m: np.ndarray

    def __post_init__(self) -> None:
        for name, shape in (("com_pos_m", (3,)), ("R_world_body", (3, 3)), ("com_vel_mps", (3,)),
                            ("omega_body_radps", (3,)), ("feet_m", (N_FEET, 3))):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise ValueError(f"StartState.{name}: expected finite {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


@dataclass(frozen=True, eq=False)
class Reference:
    """The reference trajectory over takeoff, at the NLP's knots (N = knots, K = N - 1 intervals).

    Attributes:
        t_knots_s: (N,) knot times, s, from 0 to T.
        x_ref: (N, 12) reference SRB state [p world m, Theta rad (``euler_seq``), v world m/s, w body rad/s].
        R_ref: (N, 3, 3) reference body-to-world rotations.
        f_ref_world_n: (K, 4, 3) reference ground forces per interval, world, N.
        feet_ref_world_m: (K, 4, 3) reference foot positions (under the hips, or a pronk's last stance's footholds
            its liftoff is within reach of), world, m.
        contacts: (K, 4) bool stance schedule per interval.
        euler_seq: Euler sequence of the planner's orientation coordinates.
        x0: (12,) initial state; feet0_world_m (4, 3) initial foot positions (on the terrain).
        target_com_world_m: (3,) desired COM position at touchdown.
        flight_time_s: reference flight duration dT.
        accel_xy_mps2: (2,) horizontal reference acceleration during takeoff: constant, or (a liftoff brought
            within the legs' reach: a ramp) its mean, (v_xy,N - v_xy,0) / T.
        alpha_radps2: constant angular acceleration about ``axis_body`` during takeoff.
        axis_body: (3,) unit rotation axis, body frame; angle_total_rad the total rotation.
    """

    t_knots_s: np.ndarray
    x_ref: np.ndarray
    R_ref: np.ndarray
    f_ref_world_n: np.ndarray
    feet_ref_world_m: np.ndarray
    contacts: np.ndarray
    euler_seq: str
    x0: np.ndarray
    feet0_world_m: np.ndarray
    target_com_world_m: np.ndarray
    flight_time_s: float
    accel_xy_mps2: np.ndarray
    alpha_radps2: float
    axis_body: np.ndarray
    angle_total_rad: float

    @property
    def liftoff_pos_m(self) -> np.ndarray:
        return self.x_ref[-1, 0:3]

    @property
    def liftoff_vel_mps(self) -> np.ndarray:
        return self.x_ref[-1, 6:9]


def vertical_profile(contacts: np.ndarray, dt_s: float, beta: float, gamma: "float | np.ndarray", f_max_n: float,
                     mass_kg: float, v0_z_mps: float, z0_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference's vertical COM acceleration, velocity and height over the takeoff (the NLP's steps).

    ``a_z(t_k) = (beta + gamma t_k / T) sum_i phi_i(t_k) f_max / m`` while a foot is down
    (never below -g: the ground can only push), ``-g`` in flight. ``gamma`` may be an array
    (G,) of candidates: the results then have a leading axis of G.

    Returns:
        a_z (..., K) m/s^2 per interval; v_z (..., K+1) m/s and z (..., K+1) m at the knots.
    """
    contacts = np.asarray(contacts, dtype=bool)
    K = contacts.shape[0]
    T = K * dt_s
    t = np.arange(K) * dt_s
    g = np.asarray(gamma, dtype=float)[..., None]
    push = (beta + g * t / T) * (contacts.sum(axis=1) * f_max_n / mass_kg)
    a_z = np.maximum(np.where(contacts.any(axis=1), push, -GRAVITY_MPS2), -GRAVITY_MPS2)
    zero = np.zeros(a_z.shape[:-1] + (1,))
    v_z = v0_z_mps + np.concatenate([zero, np.cumsum(a_z * dt_s, axis=-1)], axis=-1)
    z = z0_m + np.concatenate([zero, np.cumsum(v_z[..., :-1] * dt_s + 0.5 * a_z * dt_s * dt_s, axis=-1)], axis=-1)
    return a_z, v_z, z


def initial_com_height_m(spec: MotionSpec, robot: RobotParams) -> float:
    """COM height above the terrain at the start: the motion's, or a crouch (stand) / standing (running)."""
    if spec.initial.com_height_m is not None:
        return spec.initial.com_height_m
    if spec.gait == "stand":
        return robot.com_height_stand_m - robot.crouch_depth_m
    return robot.com_height_stand_m


def liftoff_within_reach(p_lo: np.ndarray, v_lo: np.ndarray, flight_s: float, feet_m: np.ndarray, robot: RobotParams,
                         land_xy: np.ndarray, z_td: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A reference liftoff from a stand, COM ``p_lo`` (3,) at ``v_lo`` (3,) m/s with its flight of ``flight_s`` s
    (world), as the optimised takeoff can fly it: itself if it is within the legs' reach of the feet, else the liftoff
    on that reach nearest to it in direction, with its flight. Returns the liftoff COM (3,), velocity (3,) m/s and
    flight time, s.

    ``feet_m`` (3,): the feet's point under the COM at the start (world; the start's xy at its ground). The
    reference's push is integrated without the legs: from a stand its liftoff can be further from the feet than a
    leg reaches (platform_jump's 0.11 m higher than its optimised takeoff's). The optimised takeoff's reach rows hold
    each hip within ``l_max`` (``robot.leg_reach_max_m``, the least) of its foot, and it lifts off on that bound, near
    the point of it on the line from the feet to the reference's hips (a level trunk: ``robot.hip_pos_body_m``'s mean
    height above the COM). platform_jump at reference.gamma 0.725 and 0.75, (x, z) m: the reference at (0.104, 0.414)
    and (0.098, 0.427), that point at (0.077, 0.303) and (0.073, 0.304), the optimised liftoff at (0.086, 0.301) and
    (0.077, 0.303). The liftoff there keeps the reference's vertical speed and lands on ``land_xy`` (the optimiser
    holds the landing: faster horizontally, for the shorter flight) at the touchdown COM height ``z_td``."""
    p_lo, v_lo = np.asarray(p_lo, dtype=float), np.asarray(v_lo, dtype=float)
    l_max, hip = float(np.min(robot.leg_reach_max_m)), np.array([0.0, 0.0, float(np.mean(robot.hip_pos_body_m[:, 2]))])
    d = p_lo + hip - np.asarray(feet_m, dtype=float)             # the feet to the (level) hips at the liftoff
    dist = float(np.linalg.norm(d))
    if dist <= l_max:
        return p_lo, v_lo, float(flight_s)
    p = np.asarray(feet_m, dtype=float) + d * (l_max / dist) - hip
    v_z = float(v_lo[2])
    disc = v_z * v_z + 2.0 * GRAVITY_MPS2 * (float(p[2]) - z_td)
    if disc < 0.0 or v_z + math.sqrt(disc) <= 0.0:
        return p_lo, v_lo, float(flight_s)
    T = (v_z + math.sqrt(disc)) / GRAVITY_MPS2
    return p, np.array([*((np.asarray(land_xy, dtype=float) - p[:2]) / T), v_z]), T


# _push_to_liftoff's Newton solve of the push's (beta, gamma): at most this many steps, to this residual (m/s and m).
PUSH_NEWTON_ITERATIONS: int = 20
PUSH_TOL: float = 1e-12

# The step a takeoff foothold is set back from an edge in (takeoff_footholds_back_from_edges), m.
FOOTHOLD_SETBACK_STEP_M: float = 0.001


def shank_pitch_rad(robot: RobotParams, leg: int, along_m: float, up_m: float) -> float:
    """The shank's pitch in the leg's plane, rad (0: the knee straight above the foot's sphere centre; positive: the
    knee ahead of it), for the hip joint ``along_m`` ahead of and ``up_m`` above that centre in the plane (thigh and
    shank, ``robot.thigh_length_m`` and ``shank_length_m``, the knee behind the hip-foot line: the robots' knees point
    backwards); a hip beyond their reach straightens the leg along the hip-foot line."""
    reach = math.hypot(along_m, up_m)
    l1, l2 = float(robot.thigh_length_m[leg]), float(robot.shank_length_m[leg])
    cos_foot = (l2 * l2 + reach * reach - l1 * l1) / (2.0 * l2 * max(reach, 1e-12))
    return math.atan2(along_m, up_m) - math.acos(min(max(cos_foot, -1.0), 1.0))


def takeoff_footholds_back_from_edges(terrain: Any, robot: RobotParams, feet0_m: np.ndarray, hips0_m: np.ndarray,
                                      hips_lo_m: np.ndarray, heading_xy: np.ndarray) -> np.ndarray:
    """(4, 3) the start footholds of a takeoff from a stand (``feet0_m`` (4, 3) under the hips, world), each set back
    from an edge its foot would roll over in the push, by the least :data:`FOOTHOLD_SETBACK_STEP_M` steps that keep it
    clear.

    A planted foot is a sphere fixed to its shank: while the legs push, the shank turns (from the crouch's hips
    ``hips0_m`` (4, 3) to the liftoff's ``hips_lo_m`` (4, 3), the hip joints, world: :func:`shank_pitch_rad` in the
    leg's plane along the heading ``heading_xy``, world xy) and the sphere rolls along the heading by at most its
    radius times that turn (rolling without slipping; the push's friction on the foot points forward, so a foot that
    slips slips back). A foot standing within that roll of the edge of the ground it stands on (a box it takes off
    from, a box's face in front of it) would put its contact onto the rim in the push (a Mini Cheetah's front foot
    3 mm inside a box's edge rolled 8 mm onto it, half the 17 mm its shank's 50 deg turn bounds: a strike). Its
    sphere's centre, rolled that far, must stay over ground of its own height: otherwise the foothold moves back
    against the roll until it does (by less than the roll).
    """
    hx, hy = (float(v) for v in np.asarray(heading_xy, dtype=float)[:2])
    n = max(math.hypot(hx, hy), 1e-12)
    ux, uy = hx / n, hy / n
    r = robot.foot_radius_m
    out = np.array(feet0_m, dtype=float)
    # Plain floats from here (a few dozen operations per foot; numpy's per-call cost would be most of them).
    for k, ((fx, fy, fz), hip0, hip_lo) in enumerate(zip(out.tolist(), np.asarray(hips0_m).tolist(),
                                                         np.asarray(hips_lo_m).tolist())):
        turn = []
        for hx_k, hy_k, hz_k in (hip0, hip_lo):
            dx, dy, dz = hx_k - fx, hy_k - fy, hz_k - (fz + r)
            # The hip from the foot's centre along the heading, and in the leg's plane across it: what is left of the
            # rest once the knee's lateral offset (perpendicular to the plane) is taken out.
            across = dy * ux - dx * uy
            up = math.sqrt(max(across * across + dz * dz - float(robot.knee_lateral_m[k]) ** 2, 1e-12))
            turn.append(shank_pitch_rad(robot, k, dx * ux + dy * uy, up))
        roll = r * (turn[1] - turn[0])
        steps = 0
        while steps * FOOTHOLD_SETBACK_STEP_M < abs(roll):
            along = roll - math.copysign(steps * FOOTHOLD_SETBACK_STEP_M, roll)
            z = terrain.height_m(fx + along * ux, fy + along * uy)
            if math.isfinite(z) and abs(z - fz) < 1e-9:
                break
            steps += 1
        if steps:
            back = math.copysign(steps * FOOTHOLD_SETBACK_STEP_M, roll)
            out[k, 0], out[k, 1] = fx - back * ux, fy - back * uy
    return out


def build_reference(spec: MotionSpec, robot: RobotParams, start: StartState | None = None) -> Reference:
    """Reference state, forces and feet for ``spec`` (docs/method.md sec. 2), from ``start`` if given.

    Raises:
        InfeasibleError: the target cannot be reached by any liftoff within the
            reference's vertical push, friction or f_max (the message names the field),
            or a stance foot of ``start`` has no ground under it.
    """
    src = spec.source
    K = spec.takeoff.intervals
    dt = spec.takeoff.dt_s
    T = spec.takeoff.duration_s
    m = robot.mass_kg
    contacts = spec.contacts
    t = np.arange(K + 1) * dt
    terrain = spec.terrain

    if start is None:
        x_s, y_s = spec.nominal_start_xy_m
        z_ground0 = terrain.height_m(x_s, y_s)
        if not math.isfinite(z_ground0):
            raise InfeasibleError(f"{src}: terrain: the robot starts over a gap at ({x_s:g}, {y_s:g})")
        h0 = initial_com_height_m(spec, robot)
        p0 = np.array([x_s, y_s, z_ground0 + h0])
        v0 = np.array([spec.initial.speed_mps, 0.0, 0.0])
        # Crouching must leave the hips above the feet.
        hip_height = h0 + float(np.mean(robot.hip_pos_body_m[:, 2]))
        if hip_height < robot.min_start_hip_height_m:
            raise InfeasibleError(f"{src}: initial.height: {h0:.3f} m puts the hips {hip_height:.3f} m above the ground; the legs cannot fold that far")
    else:
        p0 = start.com_pos_m.copy()
        v0 = start.com_vel_mps.copy()

    # Vertical: the authored acceleration, integrated with forward Euler.
    a_z, v_z, z = vertical_profile(contacts, dt, spec.reference.beta, spec.reference.gamma, spec.physics.f_max_n, m,
                                   float(v0[2]), float(p0[2]))

    dx, dy = spec.landing.target_xy_m
    world_xy = spec.landing_xy_world_m
    land_xy = p0[:2] + np.array([dx, dy]) if world_xy is None else np.array(world_xy, dtype=float)
    z_ground_td = terrain.height_m(float(land_xy[0]), float(land_xy[1]))
    if not math.isfinite(z_ground_td):
        raise InfeasibleError(f"{src}: landing.target: ({dx:g}, {dy:g}) m lands over a gap")
    if spec.landing.target_dz_m is not None:
        z_td = p0[2] + spec.landing.target_dz_m
    else:
        z_td = z_ground_td + robot.com_height_stand_m
    disc = v_z[-1] ** 2 + 2.0 * GRAVITY_MPS2 * (z[-1] - z_td)
    if disc < 0.0 or v_z[-1] + math.sqrt(max(disc, 0.0)) <= 0.0:
        apex = z[-1] + max(v_z[-1], 0.0) ** 2 / (2 * GRAVITY_MPS2)
        raise InfeasibleError(
            f"{src}: landing.target: touchdown COM height {z_td:.3f} m is above the reference apex {apex:.3f} m "
            f"(liftoff v_z {v_z[-1]:.2f} m/s); raise reference.gamma or lower the target")
    dT = (v_z[-1] + math.sqrt(disc)) / GRAVITY_MPS2

    # Horizontal: constant a_xy, so v_N = v0 + a T and (the NLP's COM steps are exact) p_N = p0 + v0 T + a T^2 / 2.
    s_pos = T * T / 2.0
    a_xy = (land_xy - p0[:2] - v0[:2] * (T + dT)) / (s_pos + T * dT)
    k = np.arange(K + 1)
    v_xy = v0[:2] + np.outer(k * dt, a_xy)
    p_xy = p0[:2] + np.outer(k * dt, v0[:2]) + np.outer((k * dt) ** 2 / 2.0, a_xy)
    a_xy_k = np.repeat(a_xy[None, :], K, axis=0)           # (K, 2) per interval
    last_feet = None        # a last stance's footholds (4, 3) and first knots (4,), its liftoff brought within reach
    if start is None and contacts[0].all() and spec.rotation.angle_deg == 0.0:
        # From a stand without a spin, a liftoff beyond the legs' reach is brought onto it (liftoff_within_reach)
        # and the push re-shaped to end there (_push_to_liftoff): the cost then tracks a takeoff the legs can fly
        # (see the module docstring). A spin keeps its own: over the shorter flight it would need a faster one.
        p_lo, v_lo, dT_lo = liftoff_within_reach(np.array([*p_xy[K], z[K]]), np.array([*v_xy[K], v_z[K]]), dT,
                                                 np.array([p0[0], p0[1], z_ground0]), robot, land_xy, z_td)
        reached = None if dT_lo == dT else _push_to_liftoff(spec, m, p0, v0, p_lo, v_lo)
        if reached is not None:
            a_z, v_z, z, a_xy_k, v_xy, p_xy = reached
            dT = dT_lo
            a_xy = (v_xy[K] - v_xy[0]) / T
    elif spec.is_running and contacts[-1].all() and spec.rotation.angle_deg == 0.0:
        # A running takeoff that lifts off from all four feet (a pronk's) likewise, about the footholds of its last
        # stance (_running_liftoff_within_reach); they become that stance's reference footholds below.
        reached_run = _running_liftoff_within_reach(spec, robot, p0, v0, np.array([*p_xy[K], z[K]]), dT, land_xy,
                                                    z_td)
        if reached_run is not None:
            (a_z, v_z, z, a_xy_k, v_xy, p_xy), last_feet = reached_run
            a_xy = (v_xy[K] - v_xy[0]) / T
    p_ref = np.column_stack([p_xy, z])
    v_ref = np.column_stack([v_xy, v_z])

    # Rotation about one body axis with constant alpha from the onset knot k0 on (w = 0 up
    # to it; k0 = 0 is eq. 16). With n = K - k0 Euler steps theta_LO = alpha dt^2 n (n - 1) / 2
    # and w_LO = alpha n dt.
    axis = np.asarray(spec.rotation.axis_body, dtype=float)
    theta_total = math.radians(spec.rotation.angle_deg)
    k0 = min(int(round(spec.rotation.onset * K)), K - 1)
    n_rot = K - k0
    alpha = theta_total / (dt * dt * n_rot * (n_rot - 1) / 2.0 + n_rot * dt * dT)
    j = np.maximum(k - k0, 0)
    omega = alpha * j * dt
    theta = alpha * dt * dt * j * np.maximum(j - 1, 0) / 2.0
    seq = sequence_for_axis(axis)
    R_ref = np.array([so3_exp(th * axis) for th in theta])
    euler = unwrap_euler(euler_from_rotation(R_ref, seq))
    w_ref = np.outer(omega, axis)
    x_ref = np.column_stack([p_ref, euler, v_ref, w_ref])
    if start is None:
        x0 = x_ref[0].copy()
        R0 = R_ref[0]
    else:
        # The measured attitude in the planner's coordinates, on the branch nearest the reference's.
        R0 = start.R_world_body
        theta0 = np.asarray(euler_from_rotation(R0, seq), dtype=float)
        theta0 = euler[0] + (theta0 - euler[0] + math.pi) % (2.0 * math.pi) - math.pi
        x0 = np.concatenate([p0, theta0, v0, start.omega_body_radps])

    f_ref = _reference_forces(contacts, m, a_xy_k, a_z)
    _check_force_feasible(spec, f_ref, contacts)

    # A running takeoff keeps its footholds on the run-up's side of the obstacle.
    x_foot_max = math.inf
    if spec.obstacle is not None and spec.obstacle.kind != "none":
        x_foot_max = spec.obstacle.near_edge_m - RUN_UP_EDGE_MARGIN_M
    # Every interval's hips at once (K, 3, 4), then the terrain under each, point by point (plain floats).
    hips_xy = (p_ref[:K, :, None] + R_ref[:K] @ robot.hip_pos_body_m.T)[:, 0:2]
    x_h, y_h = np.minimum(hips_xy[:, 0], x_foot_max), hips_xy[:, 1]
    z_h = [terrain.height_m(x, y) for x, y in zip(x_h.ravel().tolist(), y_h.ravel().tolist())]
    feet_ref = np.stack([x_h, y_h, np.array([z if math.isfinite(z) else -1.0 for z in z_h]).reshape(K, N_FEET)],
                        axis=-1)
    if last_feet is not None:
        # From the middle of each foot's last stance on (the NLP's foothold guess reads that knot's): the foothold
        # its liftoff was brought within reach of. Before it, under the hips: the touchdown's is what the run-up
        # geometry keeps short of the obstacle (jumpcli.run.running), as for every other stance.
        for i, (foot, k_i) in enumerate(zip(*last_feet)):
            feet_ref[(k_i + K - 1) // 2:, i] = (min(float(foot[0]), x_foot_max), float(foot[1]), float(foot[2]))
    feet0 = np.empty((N_FEET, 3))
    hips0 = p0[:2] + (R0 @ robot.hip_pos_body_m.T).T[:, :2]
    for i in range(N_FEET):
        x_h, y_h = hips0[i]
        if start is not None and contacts[0, i]:
            x_h, y_h = start.feet_m[i, :2]
        zg = terrain.height_m(float(x_h), float(y_h))
        if contacts[0, i] and not math.isfinite(zg):
            raise InfeasibleError(f"{src}: terrain: foot {robot.leg_names[i]} starts over a gap at x = {float(x_h):.3f} m")
        feet0[i] = (x_h, y_h, zg if math.isfinite(zg) else 0.0)
    if start is None and terrain.boxes and contacts[0].all():
        # From a stand, the footholds clear of the edges the feet would roll over in the push (to the liftoff the legs
        # reach, the optimised takeoff's near neighbour).
        p_lo = liftoff_within_reach(p_ref[K], v_ref[K], dT, np.array([p0[0], p0[1], z_ground0]), robot, land_xy,
                                    z_td)[0]
        feet0 = takeoff_footholds_back_from_edges(terrain, robot, feet0, p0 + (R0 @ robot.hip_pos_body_m.T).T,
                                                  p_lo + (R_ref[K] @ robot.hip_pos_body_m.T).T, R0[:2, 0])

    return Reference(
        t_knots_s=t, x_ref=x_ref, R_ref=R_ref, f_ref_world_n=f_ref, feet_ref_world_m=feet_ref,
        contacts=contacts.copy(), euler_seq=seq, x0=x0, feet0_world_m=feet0,
        target_com_world_m=np.array([land_xy[0], land_xy[1], z_td]), flight_time_s=dT,
        accel_xy_mps2=a_xy, alpha_radps2=alpha, axis_body=axis, angle_total_rad=theta_total,
    )


def _running_liftoff_within_reach(spec: MotionSpec, robot: RobotParams, p0_m: np.ndarray, v0_mps: np.ndarray,
                                  p_lo_m: np.ndarray, flight_s: float, land_xy: np.ndarray,
                                  z_td: float) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, np.ndarray]] | None:
    """The push of a running takeoff that lifts off from all four feet, re-shaped (:func:`_push_to_liftoff`) to lift
    off within the legs' reach of its last stance's footholds; None where its own liftoff is within reach already, a
    foothold is over a gap or the re-shaped push breaks the force checks (the motion's own push then stays).

    ``p0_m``, ``v0_mps`` (3,): the takeoff's start (world, m, m/s); ``p_lo_m`` (3,) and ``flight_s`` (s): the
    motion's own reference liftoff and flight to ``land_xy`` (2,) at the touchdown COM height ``z_td``. The footholds
    are the ones the NLP is given for the motion's own reference (:mod:`jumpcli.plan.trajopt`'s guess): the level
    hips' (x, y) at the middle of each foot's last stance, on the ground there. The liftoff is pulled onto the least
    ``l_max`` from their mean, along the line from it to the hips' mean (:func:`liftoff_within_reach`'s rule), and
    flies the motion's own flight time to the target.

    Returns:
        The re-shaped push (:func:`_push_to_liftoff`'s arrays) and the last stance's footholds (4, 3), m, with the
        knot each foot's last stance starts at (4,).
    """
    contacts, K, dt = spec.contacts, spec.contacts.shape[0], spec.takeoff.dt_s
    T = K * dt
    # Each foot's last stance starts after its last swing interval (at 0 if it never swings).
    k_start = np.array([0 if contacts[:, i].all() else K - int(np.argmin(contacts[::-1, i])) for i in range(N_FEET)])
    mid = (k_start + K - 1) // 2
    hip = robot.hip_pos_body_m
    # The motion's own push (constant a_xy, as build_reference's) at each foot's mid-stance, the foot under its hip.
    a_own = (land_xy - p0_m[:2] - v0_mps[:2] * (T + flight_s)) / (T * T / 2.0 + T * flight_s)
    feet_xy = p0_m[:2] + np.outer(mid * dt, v0_mps[:2]) + np.outer((mid * dt) ** 2 / 2.0, a_own) + hip[:, :2]
    z_feet = np.array([spec.terrain.height_m(x, y) for x, y in feet_xy.tolist()])
    if not np.all(np.isfinite(z_feet)):
        return None
    feet = np.column_stack([feet_xy, z_feet])
    point, hip_mean = feet.mean(axis=0), hip.mean(axis=0)
    d = np.asarray(p_lo_m, dtype=float) + hip_mean - point
    dist = float(np.linalg.norm(d))
    l_max = float(np.min(robot.leg_reach_max_m))
    if dist <= l_max:
        return None
    p_lo = point + d * (l_max / dist) - hip_mean
    v_lo = np.array([*((land_xy - p_lo[:2]) / flight_s),
                     (z_td - float(p_lo[2]) + 0.5 * GRAVITY_MPS2 * flight_s * flight_s) / flight_s])
    out = _push_to_liftoff(spec, robot.mass_kg, p0_m, v0_mps, p_lo, v_lo)
    return None if out is None else (out, (feet, k_start))


def _reference_forces(contacts: np.ndarray, mass_kg: float, a_xy: np.ndarray, a_z: np.ndarray) -> np.ndarray:
    """(K, 4, 3) the reference forces, world, N: each interval's net force ``m (a - g)`` (``a_xy`` (K, 2), ``a_z``
    (K,), m/s^2) split evenly over the feet that are down (``contacts`` (K, 4))."""
    a_ref = np.column_stack([a_xy, a_z])
    n_down = contacts.sum(axis=1)
    share = np.where(contacts, 1.0 / np.maximum(n_down, 1)[:, None], 0.0)
    f_net = mass_kg * (a_ref - GRAVITY_WORLD_MPS2[None, :])
    return share[:, :, None] * np.where(n_down[:, None] > 0, f_net, 0.0)[:, None, :]


def _push_to_liftoff(spec: MotionSpec, mass_kg: float, p0_m: np.ndarray, v0_mps: np.ndarray, p_lo_m: np.ndarray,
                     v_lo_mps: np.ndarray) -> tuple[np.ndarray, ...] | None:
    """The reference push of ``spec``'s takeoff from ``p0_m``, ``v0_mps`` (3,) that ends at the liftoff ``p_lo_m``,
    ``v_lo_mps`` (3,), world, with the NLP's steps: vertically :func:`vertical_profile`'s form, its ``beta`` and
    ``gamma`` solved for (Newton's method from the motion's: the profile is piecewise linear in them, its pieces
    where the push is clipped at -g, so a few steps end on the root); horizontally an acceleration ramp
    ``a0 + a1 t / T`` per axis (linear in a0, a1: solved directly).

    Returns:
        a_z (K,), v_z (K+1,), z (K+1,), a_xy (K, 2), v_xy (K+1, 2), p_xy (K+1, 2) (m/s^2, m/s, m), or None where the
        vertical solve does not converge or the push breaks the force checks (:func:`_force_infeasibility`): the
        motion's own push then stays.
    """
    contacts, dt_s, f_max_n = spec.contacts, spec.takeoff.dt_s, spec.physics.f_max_n
    beta, gamma = spec.reference.beta, spec.reference.gamma
    K = contacts.shape[0]
    T = K * dt_s
    t = np.arange(K) * dt_s
    c = contacts.sum(axis=1) * f_max_n / mass_kg
    # d z_K / d a_j over the intervals (z_K = z_0 + sum_k v_k dt + a_k dt^2 / 2, v_k = v_0 + dt sum_{j<k} a_j).
    lever = dt_s * dt_s * (K - np.arange(K) - 0.5)
    theta = np.array([beta, gamma], dtype=float)
    target = np.array([float(v_lo_mps[2]), float(p_lo_m[2])])
    for _ in range(PUSH_NEWTON_ITERATIONS):
        a_z, v_z, z = vertical_profile(contacts, dt_s, float(theta[0]), float(theta[1]), f_max_n, mass_kg,
                                       float(v0_mps[2]), float(p0_m[2]))
        miss = np.array([v_z[-1], z[-1]]) - target
        if np.max(np.abs(miss)) <= PUSH_TOL:
            break
        free = contacts.any(axis=1) & (a_z > -GRAVITY_MPS2)
        da = np.column_stack([c * free, c * free * t / T])              # d a_k / d (beta, gamma)
        jac = np.vstack([dt_s * da.sum(axis=0), lever @ da])
        if abs(np.linalg.det(jac)) < 1e-12:
            return None
        theta = theta - np.linalg.solve(jac, miss)
    else:
        return None
    # Horizontal: the two ramps' basis responses (v_K, p_K) per unit a0, a1, then each axis solved.
    ramp = np.column_stack([np.ones(K), t / T])                          # (K, 2)
    resp = np.vstack([dt_s * ramp.sum(axis=0), lever @ ramp])            # [v_K; p_K] per (a0, a1)
    rhs = np.vstack([v_lo_mps[:2] - v0_mps[:2], p_lo_m[:2] - p0_m[:2] - v0_mps[:2] * T])      # (2, 2): rows v, p
    coef = np.linalg.solve(resp, rhs)                                    # (2 coefficients, 2 axes)
    a_xy = ramp @ coef                                                   # (K, 2)
    zero = np.zeros((1, 2))
    v_xy = v0_mps[:2] + np.concatenate([zero, np.cumsum(a_xy * dt_s, axis=0)])
    p_xy = p0_m[:2] + np.concatenate([zero, np.cumsum(v_xy[:-1] * dt_s + 0.5 * a_xy * dt_s * dt_s, axis=0)])
    if _force_infeasibility(spec, _reference_forces(contacts, mass_kg, a_xy, a_z)) is not None:
        return None
    return a_z, v_z, z, a_xy, v_xy, p_xy


def _check_force_feasible(spec: MotionSpec, f_ref: np.ndarray, contacts: np.ndarray) -> None:
    """The reference push must fit friction and f_max over the takeoff (:func:`_force_infeasibility`).

    Raises:
        InfeasibleError: it does not (the message names the field).
    """
    why = _force_infeasibility(spec, f_ref)
    if why is not None:
        raise InfeasibleError(f"{spec.source}: {why}")


def _force_infeasibility(spec: MotionSpec, f_ref: np.ndarray) -> str | None:
    """Why the reference forces ``f_ref`` (K, 4, 3), N, do not fit friction and f_max over the takeoff, or None.

    Friction is checked on the takeoff's total impulse (horizontal against mu times
    vertical): the optimiser may shape the push in time, but no shaping beats that.
    """
    mu, f_max = spec.physics.mu, spec.physics.f_max_n
    impulse = f_ref.sum(axis=(0, 1)) * spec.takeoff.dt_s
    ratio = float(np.max(np.abs(impulse[:2]))) / max(float(impulse[2]), 1e-9)
    if ratio > mu:
        return (f"landing.target: needs a horizontal push of {ratio:.2f} x the vertical one over "
                f"takeoff, beyond physics.mu = {mu:g}; choose a nearer target or raise reference.gamma")
    fz = f_ref[..., 2]
    if (fz > f_max + 1e-9).any():
        return (f"reference: the vertical push needs {float(fz.max()):.0f} N per foot, beyond "
                f"physics.f_max = {f_max:g} N; lower reference.gamma")
    return None
