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

Reference forces: f_i = phi_i / Phi * m (a - g). Reference feet: under the hips.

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
        feet_ref_world_m: (K, 4, 3) reference foot positions (under the hips), world, m.
        contacts: (K, 4) bool stance schedule per interval.
        euler_seq: Euler sequence of the planner's orientation coordinates.
        x0: (12,) initial state; feet0_world_m (4, 3) initial foot positions (on the terrain).
        target_com_world_m: (3,) desired COM position at touchdown.
        flight_time_s: reference flight duration dT.
        accel_xy_mps2: (2,) constant horizontal reference acceleration during takeoff.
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

    # Forces: the net force split evenly over the feet that are down.
    a_ref = np.column_stack([np.repeat(a_xy[None, :], K, axis=0), a_z])
    n_down = contacts.sum(axis=1)
    share = np.where(contacts, 1.0 / np.maximum(n_down, 1)[:, None], 0.0)
    f_net = m * (a_ref - GRAVITY_WORLD_MPS2[None, :])
    f_ref = share[:, :, None] * np.where(n_down[:, None] > 0, f_net, 0.0)[:, None, :]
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

    return Reference(
        t_knots_s=t, x_ref=x_ref, R_ref=R_ref, f_ref_world_n=f_ref, feet_ref_world_m=feet_ref,
        contacts=contacts.copy(), euler_seq=seq, x0=x0, feet0_world_m=feet0,
        target_com_world_m=np.array([land_xy[0], land_xy[1], z_td]), flight_time_s=dT,
        accel_xy_mps2=a_xy, alpha_radps2=alpha, axis_body=axis, angle_total_rad=theta_total,
    )


def _check_force_feasible(spec: MotionSpec, f_ref: np.ndarray, contacts: np.ndarray) -> None:
    """The reference push must fit friction and f_max over the takeoff.

    Friction is checked on the takeoff's total impulse (horizontal against mu times
    vertical): the optimiser may shape the push in time, but no shaping beats that.
    """
    mu, f_max = spec.physics.mu, spec.physics.f_max_n
    impulse = f_ref.sum(axis=(0, 1)) * spec.takeoff.dt_s
    ratio = float(np.max(np.abs(impulse[:2]))) / max(float(impulse[2]), 1e-9)
    if ratio > mu:
        raise InfeasibleError(
            f"{spec.source}: landing.target: needs a horizontal push of {ratio:.2f} x the vertical one over "
            f"takeoff, beyond physics.mu = {mu:g}; choose a nearer target or raise reference.gamma")
    fz = f_ref[..., 2]
    if (fz > f_max + 1e-9).any():
        raise InfeasibleError(
            f"{spec.source}: reference: the vertical push needs {float(fz.max()):.0f} N per foot, beyond "
            f"physics.f_max = {f_max:g} N; lower reference.gamma")
