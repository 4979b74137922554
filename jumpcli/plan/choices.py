"""What a motion file leaves out, chosen by rule: the takeoff horizon, the vertical push, the spin's onset.

A motion file says what the user wants (where to land, how far to turn, over what);
how hard the legs push and when the spin starts are the tool's to choose. Each choice is
the result of a rule stated here, computed from the motion (its contact schedule, target,
rotation and terrain) and the robot (mass, inertia, hip layout, force bound); explicit
keys in the file always win. Every choice is returned as a :class:`Choice` (the key, the
value, the rule's reason) and reported in the plan summary, its JSON and the plan file.

The takeoff horizon (chosen when the file is read, :func:`jumpcli.plan.motion.default_takeoff`): the
paper's, by gait: 13 knots of 20 ms from a stand, 17 of 25 ms continuing a running gait.

A running takeoff (:func:`_running_rules`) continues a gait at speed from a measured state: its
``beta`` is half the paper's (the body is already moving: it need not crouch first), its push
starts from 0.4, and the tracking weights on the COM's position and velocity and on the whole
robot's spin are three times the static ones (it starts off its plan, from the run-up).

The push: the reference's vertical acceleration ``(beta + gamma t/T) sum phi f_max / m``
(:func:`jumpcli.plan.reference.vertical_profile`) keeps ``beta`` and takes the
*least* ``gamma``, from the paper's 0.45 up (0.4 running), in steps of :data:`GAMMA_STEP`, whose
reference takeoff and flight

1. **fall onto the landing**: the apex is at least :func:`landing_fall_m` above the
   touchdown COM height (the legs need that long to take their landing pose);
2. **clear the terrain**: no foot (hanging ``com_height_stand`` below the COM under its
   hip, the pose the flight holds; from a stand, swinging there from where it stood as the
   flight tucks it) passes through a platform, a hurdle or a gap's far
   side on the way (the box the robot takes off from while rising, and the one it lands
   on at touchdown, excepted), with :data:`CLEARANCE_M` to spare; from a stand, also from the liftoff
   the legs reach (:func:`liftoff_within_reach`);
3. **land a spin the landing can stop**: the liftoff spin about the rotation axis is at
   most ``sqrt(2 alpha theta)``: the rate the feet's largest landing torque (all four
   down, half of them at f_max, :func:`torque_capacity_nm`) stops within
   ``theta`` = half the upright tilt of :data:`jumpcli.constants.UPRIGHT_TILT_MAX_DEG`;
4. **stay within the robot**: every foot's reference force within f_max, the takeoff's
   horizontal impulse within friction (``mu`` times the vertical one), and, from a stand
   (the feet where they are until liftoff), the COM's travel while they push within the
   legs' horizontal reach from the starting hip height (``sqrt(l_max^2 - h_hip^2)``: the
   hips rise, never sink, on the way to liftoff);
5. **land its feet on the landing patch** (terrain only): where the tracker's landing pose puts them
   (:func:`landing_feet_offsets_m`: the stand feet and the capture step of this push's touchdown
   velocity), each foot's sphere and :data:`LANDING_EDGE_MARGIN_M` about it on the flat patch of the
   target; a foot that would not is stepped towards the COM along the travel, by at most
   ``1 - landing_friction_fraction`` of its distance from it (:func:`landing_foot_steps_m`; the flight and
   the landing put it there).

After the solve (:func:`raise_push_for_clearance`, from :func:`jumpcli.plan.planner.plan_motion`): the optimised
flight must clear the terrain too (its liftoff is not the reference's). One that does not is planned again at the
push its measured shortfall asks for (the shortfall over the flight's loss of it per unit of push: the reference's
for the first raise, then the secant of the last two plans; a step where it comes down with a foot over a box, or
where its takeoff still folds a knee below the ground because the knee rule's footholds would bring the flight
down lower: :func:`jumpcli.plan.trajopt.solve_takeoff`'s ``flight_shortfall``), at most :data:`PUSH_RAISES_MAX`
times; one that a raise did not lift is refused.

The spin's onset: the *latest* onset (at most :data:`ONSET_MAX`) at which the reference's
constant angular acceleration still needs at most half the torque the stance feet can
give about the axis while they push (:func:`torque_capacity_nm` at the reference's
vertical force): the less the trunk turns while the feet are down, the less the legs
lag behind it (with the feet planted the trunk turns ahead of the robot as a whole) and
the closer the liftoff is to the plan's. Half is a margin, kept where some onset leaves
it: the capacity already carries the reference's push (it shifts that force from one side
to the other), so where no onset leaves half, the latest onset within the whole capacity
(:data:`SPIN_TORQUE_FRACTIONS`) is still a spin-up the feet can give at every interval.
A flip on the Go1 is such a motion: its four feet's bound is 5.4 times its weight (the Mini
Cheetah's 6.4), so a push's flight is shorter and its spin faster, and only pushes from 0.775
up lift off at a spin its landing stops; these near f_max by liftoff, where the feet have
little force left to shift, and their best onset needs 0.65 of the capacity or more (the Mini
Cheetah's flip 0.40).

No ``gamma`` that meets all five (or, for a push the file gives, a landing that leaves a foot on an edge):
:class:`jumpcli.errors.InfeasibleError`, naming the limit that binds.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from jumpcli.constants import GRAVITY_MPS2, N_FEET, UPRIGHT_TILT_MAX_DEG
from jumpcli.errors import InfeasibleError
from jumpcli.plan.motion import MotionSpec, ReferenceParams, TrackingWeights
from jumpcli.plan.reference import liftoff_within_reach
from jumpcli.robots.flight_legs import FLIGHT_TUCK_S, LANDING_FRICTION_FRACTION, landing_feet_about_com
from jumpcli.robots.params import RobotParams
from jumpcli.plan.terrain import Terrain

GAMMA_STEP: float = 0.025
# At most this many raises of the push for one motion after its optimised flight is checked (each a whole plan
# more: raise_push_for_clearance). The running draws that raise clear within one or two raises (trot_hurdle's nominal
# plan at 0.5 m/s, down on the hurdle at 0.4 and 0.425, within two), g014_run_hurdle's nominal plan (12 cm short at
# 0.4) within three. trot_hurdle's first 1.3 m/s trigger comes down on the hurdle at every push to the strongest
# (0.4-0.6): refused after four plans (40 solves), where raising a step at a time took nine (99 solves, 1.3 s of CPU).
PUSH_RAISES_MAX: int = 3
# ... and at most this many of them a step each for a flight that comes down with a foot over a box (no push lifts
# it there: only the optimiser's takeoff coming down elsewhere clears it). trot_hurdle's nominal plan at 0.5 m/s
# comes down elsewhere at its second; its first 1.3 m/s trigger at none (refused after three plans, 30 solves: a
# trigger's planning is charged to its run, and one that takes more than a gait cycle and a plan misses the next
# cycle too, the last before the hurdle: four plans, 0.6 s of CPU, left the run with no jump).
DOWN_ON_BOX_RAISES: int = 2
ONSET_MAX: float = 0.8
# Flight clearance over terrain boxes, m (a foot sphere's radius and as much again).
CLEARANCE_M: float = 0.04
# A landing foot keeps its sphere on the landing patch with this much of the tracker's landing
# error to spare, m (the bundled motions land within 2-5 cm of their targets).
LANDING_EDGE_MARGIN_M: float = 0.02
# The step a landing foot on an edge is moved onto its patch in (landing_foot_steps_m), m.
LANDING_STEP_M: float = 0.01
# Fractions of the stance feet's torque the spin-up may use, tried in turn for each push: half where an onset
# leaves that margin, else the whole (torque_capacity_nm already carries the push: the half is a margin, not the push).
SPIN_TORQUE_FRACTIONS: tuple[float, ...] = (0.5, 1.0)
# The tilt a landing may turn past level while it stops the spin: half the upright criterion.
LANDING_SPIN_TILT_FRACTION: float = 1.0
# Flight samples for the clearance check.
_CLEARANCE_SAMPLES: int = 60


@dataclass(frozen=True)
class Choice:
    """One value the tool chose for a key the motion file left out: the dotted key, the value, why."""

    key: str
    value: Any
    rule: str

    def as_dict(self) -> dict[str, Any]:
        return {"key": self.key, "value": self.value, "rule": self.rule}


# A running takeoff continues a gait at speed: half the static sink, a push from 0.4 up.
RUNNING_BETA: float = -0.05
RUNNING_GAMMA_MIN: float = 0.4
# ... and it starts from the measured run-up, off the nominal plan: the tracker three times as stiff on the
# COM's position and velocity. The spin keeps the weights' rule omega / rot = vel / pos (TrackingWeights), which
# the scale leaves at the static omega. At three times it (3) a bound's hind pair, taking over a trunk pitched ~2 deg
# nose-up from the front stance, traded forward and upward speed for the pitch rate: runs4's bounds lifted off
# 0.16 (Mini Cheetah) and 0.12 m/s (Go1) fast forward; at 1, 0.12 and 0.08 m/s.
RUNNING_TRACKING_SCALE: float = 3.0


def _running_rules(spec: MotionSpec) -> tuple[MotionSpec, list[Choice]]:
    """The running jump's push base (``reference.beta``) and tracking stiffness, where the file is silent."""
    choices: list[Choice] = []
    ref, tracking = spec.reference, spec.tracking
    if "reference.beta" not in spec.given:
        ref = dataclasses.replace(ref, beta=RUNNING_BETA)
        choices.append(Choice("reference.beta", RUNNING_BETA, "a running takeoff starts on a moving body: half "
                              "the static crouch's sink (the paper's -0.1)"))
    scaled = {}
    defaults = TrackingWeights()
    for name in ("pos", "vel"):
        if f"tracking.{name}" not in spec.given:
            # From the shared default, not the spec's value: resolving a resolved motion changes nothing.
            scaled[name] = RUNNING_TRACKING_SCALE * getattr(defaults, name)
            choices.append(Choice(f"tracking.{name}", scaled[name], "a running takeoff starts from the measured "
                                  "run-up, off its plan: three times the static tracking weight"))
    if scaled:
        tracking = dataclasses.replace(tracking, **scaled)
    return dataclasses.replace(spec, reference=ref, tracking=tracking), choices


def torque_capacity_nm(axis_body: np.ndarray, force_n: np.ndarray, n_feet: np.ndarray, robot: RobotParams,
                       f_max_n: float, mu: float) -> np.ndarray:
    """The largest torque (N m) the feet down can give about the body axis ``axis_body`` (3,) while
    they carry the vertical force ``force_n`` (...), ``n_feet`` (...) of them, each at most ``f_max_n``.

    Feet under the hips (lever arms the hips' mean |x| and |y| about the COM): about the
    roll and pitch axes by shifting the normal force from one side to the other,
    ``lever * min(F, n f_max - F)`` (one side carries at most half the feet's bound); about
    yaw by friction, ``mu F r`` at the hips' radius ``r``. Combined for an oblique axis as an
    ellipse (each principal component at its own capacity).
    """
    a = np.abs(np.asarray(axis_body, dtype=float))
    hips = robot.hip_pos_body_m
    lx, ly = float(np.mean(np.abs(hips[:, 0]))), float(np.mean(np.abs(hips[:, 1])))
    F = np.maximum(np.asarray(force_n, dtype=float), 0.0)
    shift = np.minimum(F, np.maximum(np.asarray(n_feet, dtype=float) * f_max_n - F, 0.0))
    caps = (ly * shift, lx * shift, mu * F * math.hypot(lx, ly))
    inv = sum((a[j] / np.maximum(caps[j], 1e-12)) ** 2 for j in range(3) if a[j] > 1e-12)
    return 1.0 / np.sqrt(inv)


def gamma_max(spec: MotionSpec, robot: RobotParams) -> float:
    """The strongest push f_max allows: each foot's reference force at the last stance interval within f_max,
    ``beta + gamma k/K + m g / (n f_max) <= 1``."""
    n_down = spec.contacts.sum(axis=1)
    K = spec.contacts.shape[0]
    k_last = int(np.flatnonzero(n_down > 0)[-1])
    return (1.0 - robot.weight_n / (n_down[k_last] * spec.physics.f_max_n) - spec.reference.beta) * K / max(k_last, 1)


def landing_fall_m(fall_s: float = 0.12) -> float:
    """How far the COM must fall onto the landing, m: as far as it falls in ``fall_s``.

    The default 0.12 s is the time the legs' flight PD takes to swing them into the landing
    pose (its 10-90 % rise time at the flight gains); a flight whose apex is lower above the
    landing gives them no time to get there.
    """
    return 0.5 * GRAVITY_MPS2 * fall_s ** 2


@dataclass(frozen=True)
class _Candidates:
    """The reference's vertical and rotational quantities for every candidate gamma (G,)."""

    gamma: np.ndarray
    flight_s: np.ndarray        # (G,) nan where the touchdown height is never reached
    apex_m: np.ndarray          # (G,)
    z_lo_m: np.ndarray
    v_lo: np.ndarray            # (G, 3) liftoff velocity
    p_lo: np.ndarray            # (G, 3) liftoff COM
    force_n: np.ndarray         # (G, K) vertical reference force of the interval, N


def _candidates(spec: MotionSpec, robot: RobotParams, p0: np.ndarray, v0: np.ndarray, land_xy: np.ndarray,
                z_td: float, gammas: np.ndarray) -> _Candidates:
    from jumpcli.plan.reference import vertical_profile

    c = spec.contacts
    K, dt = c.shape[0], spec.takeoff.dt_s
    T = K * dt
    a_z, v_z, z = vertical_profile(c, dt, spec.reference.beta, gammas, spec.physics.f_max_n, robot.mass_kg,
                                   float(v0[2]), float(p0[2]))
    vz_lo, z_lo = v_z[:, -1], z[:, -1]
    disc = vz_lo ** 2 + 2.0 * GRAVITY_MPS2 * (z_lo - z_td)
    ok = (disc >= 0.0) & (vz_lo + np.sqrt(np.maximum(disc, 0.0)) > 0.0)
    flight = np.where(ok, (vz_lo + np.sqrt(np.maximum(disc, 0.0))) / GRAVITY_MPS2, np.nan)
    apex = z_lo + np.maximum(vz_lo, 0.0) ** 2 / (2.0 * GRAVITY_MPS2)
    s_pos = T * T / 2.0
    dT = np.nan_to_num(flight)
    a_xy = (land_xy[None, :] - p0[None, :2] - v0[None, :2] * (T + dT)[:, None]) / (s_pos + T * dT)[:, None]
    v_lo = np.column_stack([v0[None, :2] + a_xy * T, vz_lo])
    p_lo = np.column_stack([p0[None, :2] + v0[None, :2] * T + a_xy * s_pos, z_lo])
    force = np.where(c.any(axis=1), robot.mass_kg * (a_z + GRAVITY_MPS2), 0.0)
    return _Candidates(gamma=gammas, flight_s=flight, apex_m=apex, z_lo_m=z_lo, v_lo=v_lo, p_lo=p_lo, force_n=force)


def _rotation_profile(theta_total: float, K: int, dt: float, k0: int, flight_s: float) -> tuple[float, float, float]:
    """(alpha, liftoff rate, rotation while the feet are down) of the reference's spin from knot k0."""
    n = K - k0
    alpha = theta_total / (dt * dt * n * (n - 1) / 2.0 + n * dt * flight_s)
    return alpha, alpha * n * dt, alpha * dt * dt * n * (n - 1) / 2.0


def _latest_onset(theta_total: float, K: int, dt: float, flight_s: float, I_axis: float, cap_from: np.ndarray,
                  k0_range: Any, onset_fixed: bool) -> tuple[tuple[int, float] | None, float]:
    """The latest onset in ``k0_range`` (latest first) whose reference spin-up (``I_axis`` kg m^2 times its constant
    angular acceleration) needs at most the first of :data:`SPIN_TORQUE_FRACTIONS` of the stance feet's least torque
    from it to liftoff (``cap_from`` (K,), N m) that some onset meets; the first onset if ``onset_fixed``.

    Returns:
        ((knot, liftoff rate rad/s) or None if no onset is within the whole capacity, the share of the
        capacity the chosen onset's spin-up needs, or the least share of any onset if none is chosen).
    """
    onsets = []                              # (knot, torque needed N m, capacity N m, liftoff rate rad/s)
    for k0 in k0_range:
        alpha, w_lo, _ = _rotation_profile(theta_total, K, dt, k0, flight_s)
        onsets.append((k0, I_axis * abs(alpha), float(cap_from[k0]), w_lo))
    for fraction in ((math.inf,) if onset_fixed else SPIN_TORQUE_FRACTIONS):
        for k0, need, cap, w_lo in onsets:
            if need <= fraction * cap:
                return (k0, w_lo), need / max(cap, 1e-12)
    return None, min(need / max(cap, 1e-12) for _, need, cap, _ in onsets)


def _footprint_offsets(robot: RobotParams, yaw: float | np.ndarray) -> np.ndarray:
    """(..., 4, 2) feet under the hips relative to the COM, world xy, for a trunk at ``yaw`` (...,; level)."""
    yaw = np.asarray(yaw, dtype=float)[..., None]
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = robot.foot_pos_stand_body_m[:, 0], robot.foot_pos_stand_body_m[:, 1]
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def _support_box(terrain: Terrain, x: float, y: float) -> int | None:
    best, top = None, -math.inf
    for j, b in enumerate(terrain.boxes):
        if b.kind == "platform" and b.contains_xy(x, y) and b.top_z_m > top:
            best, top = j, b.top_z_m
    return best


def higher_boxes_crossed(terrain: Terrain, liftoff_com_m: np.ndarray, touchdown_com_m: np.ndarray,
                         ground_z_m: float) -> tuple[int, ...]:
    """Indices of the terrain boxes higher than ``ground_z_m`` (the lower of the takeoff's and the
    landing's ground) that the straight line from the liftoff to the touchdown COM (world xy) passes
    over or near (within a body half-length): the boxes a flight tucks its legs for (a hurdle, the
    platform it leaves or lands on)."""
    a, b = np.asarray(liftoff_com_m, dtype=float)[:2], np.asarray(touchdown_com_m, dtype=float)[:2]
    out = []
    for j, box in enumerate(terrain.boxes):
        if box.top_z_m <= ground_z_m + 0.01:
            continue
        pts = a + np.outer(np.linspace(0.0, 1.0, 41), b - a)
        lo, hi = np.asarray(box.min_m[:2]) - 0.25, np.asarray(box.max_m[:2]) + 0.25
        if np.any(np.all((pts >= lo) & (pts <= hi), axis=1)):
            out.append(j)
    return tuple(out)


def stance_footholds_xy_m(spec: MotionSpec, feet0_xy_m: np.ndarray) -> np.ndarray | None:
    """Where the feet leave the ground, world xy (4, 2): their start ``feet0_xy_m`` (4, 2) if every foot is down
    from the takeoff's start until it lifts off for good (a takeoff from a stand: the feet stay where they are);
    None if a foot is put down again (a running gait's footholds move)."""
    c = np.asarray(spec.contacts, dtype=bool)
    if not c[0].all() or (c[1:] & ~c[:-1]).any():
        return None
    return np.asarray(feet0_xy_m, dtype=float)[:, :2]


def flight_clearance_problem(spec: MotionSpec, robot: RobotParams, p_lo: np.ndarray, v_lo: np.ndarray,
                             flight_s: float, start_xy: np.ndarray, land_xy: np.ndarray,
                             footholds_xy_m: np.ndarray | None = None) -> str | None:
    """Where the feet of a ballistic flight pass through the terrain, as a phrase; None if they clear it.

    The flight from the liftoff COM ``p_lo`` (3,) at ``v_lo`` (3,) m/s for ``flight_s`` s, world
    frame, the feet held under the hips ``com_height_stand`` below the COM (the flight pose),
    turning with the motion's yaw, or pulled in to the flight's tuck over a box higher than
    the landing spot. With ``footholds_xy_m`` (4, 2), where the feet leave the ground
    (:func:`stance_footholds_xy_m`), they swing from there to under the hips in the time the
    flight PD takes to pull a leg in (:data:`jumpcli.robots.flight_legs.FLIGHT_TUCK_S`), as the tuck; without, they
    are under the hips from liftoff on (a foot that left the ground behind its hip, where a stand
    takeoff's do, would be counted ahead of where it is: over a box edge the robot stood in
    front of). Every box the feet pass over must be cleared by
    :data:`CLEARANCE_M` (the box grown by the foot's radius and as much again: the legs swing
    a few cm about their pose), but the one the robot takes off from while it rises and the
    one it lands on once all four feet are over it.
    """
    if not spec.terrain.boxes:
        return None
    return _clearance_phrase(spec, _clearance_short_m(spec, robot, p_lo, v_lo, flight_s, start_xy, land_xy,
                                                      footholds_xy_m))


def _clearance_phrase(spec: MotionSpec, short: np.ndarray) -> str | None:
    """:func:`flight_clearance_problem`'s phrase of the shortfalls ``short`` (:func:`_clearance_short_m`): the
    first sample at which the feet are too low over a box, and by how much there."""
    hit = np.flatnonzero((short > 0.0).any(axis=1))
    if hit.size:
        j = int(np.flatnonzero(short[hit[0]] > 0.0)[0])
        b = spec.terrain.boxes[j]
        return f"the feet pass {short[hit[0], j]:.2f} m too low over {b.kind} {b.name!r}"
    return None


def takeoff_clearance_shortfall_m(spec: MotionSpec, robot: RobotParams, ref: Any, X: np.ndarray) -> float:
    """:func:`flight_clearance_shortfall_m` of the ballistic flight from the takeoff states ``X`` (N, 12) about
    ``ref`` (its liftoff ``X[-1]`` to the touchdown height of ``ref``'s target), as :func:`raise_push_for_clearance`
    measures a plan's flight, m; inf where the liftoff never comes down to that height."""
    p_lo, v_lo = np.asarray(X[-1, 0:3], dtype=float), np.asarray(X[-1, 6:9], dtype=float)
    disc = v_lo[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p_lo[2] - float(ref.target_com_world_m[2]))
    if not disc >= 0.0:
        return math.inf
    flight_s = (v_lo[2] + math.sqrt(disc)) / GRAVITY_MPS2      # as jumpcli.plan.planner.predict_flight's
    return flight_clearance_shortfall_m(spec, robot, p_lo, v_lo, flight_s, np.asarray(X[0, :2], dtype=float),
                                        np.asarray(ref.target_com_world_m[:2], dtype=float),
                                        stance_footholds_xy_m(spec, ref.feet0_world_m))


def flight_clearance_shortfall_m(spec: MotionSpec, robot: RobotParams, p_lo: np.ndarray, v_lo: np.ndarray,
                                 flight_s: float, start_xy: np.ndarray, land_xy: np.ndarray,
                                 footholds_xy_m: np.ndarray | None = None) -> float:
    """How far too low the feet of the flight of :func:`flight_clearance_problem` (the same arguments) pass the
    terrain at worst, m: the most by which they come within :data:`CLEARANCE_M` of a box they pass over
    (negative: the least margin they keep beyond it; -inf where they pass over no box)."""
    if not spec.terrain.boxes:
        return -math.inf
    short = _clearance_short_m(spec, robot, p_lo, v_lo, flight_s, start_xy, land_xy, footholds_xy_m)
    return float(np.max(short, initial=-math.inf))


def _clearance_short_m(spec: MotionSpec, robot: RobotParams, p_lo: np.ndarray, v_lo: np.ndarray, flight_s: float,
                       start_xy: np.ndarray, land_xy: np.ndarray, footholds_xy_m: np.ndarray | None) -> np.ndarray:
    """(samples, boxes) how far below each box's top plus :data:`CLEARANCE_M` the feet are at each sample of the
    flight of :func:`flight_clearance_problem` (the same arguments) while some foot is over the box (grown by the
    foot's radius and the clearance), m; -inf where none is, or where the box is the one the robot takes off
    from while it rises or the one it lands on with all four feet over it."""
    terrain = spec.terrain
    T_f = float(flight_s)
    p_lo, v_lo = np.asarray(p_lo, dtype=float), np.asarray(v_lo, dtype=float)
    tuck_s, h_tucked_leg = FLIGHT_TUCK_S, robot.tuck_length_m
    h_stand = robot.com_height_stand_m
    # Over ground higher than the landing spot the flight pulls the legs in (TrackTuning.flight_edge_*),
    # within tuck_s of liftoff.
    h_tucked = h_tucked_leg + robot.foot_radius_m - float(np.mean(robot.hip_pos_body_m[:, 2]))
    z_land_ground = terrain.height_m(float(land_xy[0]), float(land_xy[1]))
    p_td = p_lo + v_lo * T_f + np.array([0.0, 0.0, -0.5 * GRAVITY_MPS2 * T_f * T_f])
    z_lo_ground = terrain.height_m(float(start_xy[0]), float(start_xy[1]))
    tucked_flight = bool(higher_boxes_crossed(terrain, p_lo, p_td, min(z_land_ground, z_lo_ground)))
    yaw_total = math.radians(spec.rotation.angle_deg) * float(spec.rotation.axis_body[2])
    take_off_box = _support_box(terrain, float(start_xy[0]), float(start_xy[1]))
    land_box = _support_box(terrain, float(land_xy[0]), float(land_xy[1]))
    r_foot = robot.foot_radius_m
    # Every sample of the flight at once (T,): the COM, the feet (T, 4, 2), then each box's test at every sample.
    t = np.linspace(0.0, T_f, _CLEARANCE_SAMPLES)[1:]
    com = p_lo + v_lo * t[:, None]
    com[:, 2] += -0.5 * GRAVITY_MPS2 * t * t
    rising = v_lo[2] - GRAVITY_MPS2 * t > 0.0
    feet = com[:, None, :2] + _footprint_offsets(robot, yaw_total * t / max(T_f, 1e-9))
    if footholds_xy_m is not None:
        swing = np.minimum(t / tuck_s, 1.0)[:, None, None]
        held = np.asarray(footholds_xy_m, dtype=float)[None, :, :2]
        feet = held + swing * (feet - held)
    short = np.full((t.size, len(terrain.boxes)), -math.inf)
    for j, b in enumerate(terrain.boxes):
        higher = b.top_z_m > z_land_ground + 0.01
        # Pulled in over higher ground, in a flight that crosses some, and crossing the edge of the
        # box it lands on (as the flight does: TrackTuning.flight_edge_*).
        tuck = np.minimum(t / tuck_s, 1.0) if (higher or tucked_flight or j == land_box) else 0.0
        z_feet = com[:, 2] - (h_stand + tuck * (h_tucked - h_stand))
        lo, hi = np.asarray(b.min_m[:2]) - r_foot - CLEARANCE_M, np.asarray(b.max_m[:2]) + r_foot + CLEARANCE_M
        over = np.all((feet >= lo) & (feet <= hi), axis=2)
        # Every foot over the box the robot lands on is the landing itself; some of them over
        # it is crossing its edge, which they must clear. The box it takes off from is left while it rises.
        passes = over.any(axis=1)
        if j == land_box:
            passes &= ~over.all(axis=1)
        if j == take_off_box:
            passes &= ~rising
        short[passes, j] = (b.top_z_m + CLEARANCE_M - z_feet)[passes]
    return short


def _off_patch(spec: MotionSpec, x: float, y: float, z_ground: float, r: float) -> float | None:
    """The terrain height (nan over a gap) within ``r`` of a foot landing at world ``(x, y)`` that is not the landing
    patch's ``z_ground``; None if the foot and its ``r`` about it are on the patch."""
    for dx, dy in ((0.0, 0.0), (r, 0.0), (-r, 0.0), (0.0, r), (0.0, -r)):
        z = spec.terrain.height_m(x + dx, y + dy)
        if not (math.isfinite(z) and abs(z - z_ground) < 1e-6):
            return z
    return None


def _landing_footprint_problem(spec: MotionSpec, robot: RobotParams, land_xy: np.ndarray, z_ground: float,
                               offsets_m: np.ndarray) -> str | None:
    """Why the feet, ``offsets_m`` (4, 2) from the COM (world xy, :func:`landing_feet_offsets_m`), cannot all land on
    the target's flat patch (an edge, a gap), or None."""
    r = robot.foot_radius_m + LANDING_EDGE_MARGIN_M
    for k, off in enumerate(np.asarray(offsets_m, dtype=float)):
        x, y = float(land_xy[0] + off[0]), float(land_xy[1] + off[1])
        z = _off_patch(spec, x, y, z_ground, r)
        if z is not None:
            where = "a gap" if not math.isfinite(z) else f"ground {z - z_ground:+.2f} m from the landing spot's"
            return (f"foot {robot.leg_names[k]} would land at ({x:.2f}, {y:.2f}) m, within {r:.2f} m of {where}: "
                    f"the feet land {abs(off[0]):.2f} m ahead and behind the COM")
    return None


def landing_feet_offsets_m(robot: RobotParams, yaw: float, v_td_xy: np.ndarray, landing_height_m: float) -> np.ndarray:
    """(4, 2) where the feet land about the COM, world xy, m: the tracker's landing pose
    (:func:`jumpcli.robots.flight_legs.landing_feet_about_com`, as :func:`jumpcli.control.flight.landing_feet_trunk`
    places them with the default tuning) for a level touchdown at heading ``yaw`` at the horizontal velocity
    ``v_td_xy`` (2,) m/s, the COM ``landing_height_m`` above the ground.

    The stand feet, stepped by the least that brings the capture point inside their box shrunk by the landing's
    friction fraction (per axis of the heading), each no further from its hip than the robot's landing leg length
    reaches at that height. A forward jump's capture step moves every foot forward: the hind feet of a jump onto a
    box land that much further past its near edge than under their hips.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    v = np.asarray(v_td_xy, dtype=float)
    feet = landing_feet_about_com(robot.hip_pos_body_m.tolist(), robot.foot_pos_stand_body_m.tolist(),
                                  c * v[0] + s * v[1], -s * v[0] + c * v[1], float(landing_height_m),
                                  robot.landing_leg_length_m, robot.foot_radius_m)
    x, y = (np.array([f[axis] for f in feet]) for axis in (0, 1))
    return np.column_stack([c * x - s * y, s * x + c * y])


def landing_foot_steps_m(spec: MotionSpec, robot: RobotParams, land_xy: np.ndarray, z_ground: float,
                         offsets_m: np.ndarray, travel_xy: np.ndarray) -> np.ndarray | None:
    """(4, 2) how far each landing foot is stepped, world xy, m, for its sphere to come down on the target's flat
    patch (:func:`_landing_footprint_problem`'s test) when it would not from the landing pose (``offsets_m`` (4, 2)
    from the COM, world xy: :func:`landing_feet_offsets_m`); None if a foot cannot be.

    A jump onto a box that lands a little past its near edge puts the hind feet (a body's half length behind the
    COM, less the capture step) on the edge. Such a foot is stepped along the travel (``travel_xy``, world xy: from the
    start to the landing) towards the COM, by the least multiple of :data:`LANDING_STEP_M` that puts it and
    :data:`LANDING_EDGE_MARGIN_M` about it on the patch, up to ``1 - landing_friction_fraction`` of its distance from
    the COM along the travel: the landing keeps its capture point within that fraction of the stand footprint
    (``TrackTuning.landing_capture_gain``), so a stance shortened no further still holds it. The flight's landing pose
    and the landing's reach put the foot there (:func:`jumpcli.control.flight.planned_landing_steps_m`). Zero for a
    foot on the patch (every foot of a landing clear of edges: the pose is unchanged).
    """
    r = robot.foot_radius_m + LANDING_EDGE_MARGIN_M
    steps = np.zeros((N_FEET, 2))
    travel = np.asarray(travel_xy, dtype=float)
    n_travel = float(np.hypot(travel[0], travel[1]))
    keep = LANDING_FRICTION_FRACTION
    for k, off in enumerate(np.asarray(offsets_m, dtype=float)):
        x, y = float(land_xy[0] + off[0]), float(land_xy[1] + off[1])
        if _off_patch(spec, x, y, z_ground, r) is None:
            continue
        if n_travel < 1e-6:
            return None
        u = travel / n_travel
        along = float(off @ u)
        towards = -math.copysign(1.0, along) * u
        for n in range(1, int((1.0 - keep) * abs(along) / LANDING_STEP_M + 1e-9) + 1):
            step = n * LANDING_STEP_M * towards
            if _off_patch(spec, x + float(step[0]), y + float(step[1]), z_ground, r) is None:
                steps[k] = step
                break
        else:
            return None
    return steps


# The motions resolve() returned, by id: (the motion, weakly; the robot and start it was resolved for; its choices).
# Resolving one of them again for the same robot and start chooses the same (no rule reads what resolve() sets:
# the push and onset are searched from their own grids, the running rules scale the shared defaults), so it is
# returned as it is, with its choices (a benchmark or a trigger hands plan_motion a resolved motion).
_RESOLVED: dict[int, tuple[weakref.ref, RobotParams, Any, tuple[Choice, ...]]] = {}


def _resolved_before(spec: MotionSpec, robot: RobotParams, start: Any) -> tuple[Choice, ...] | None:
    """The choices of ``spec`` if :func:`resolve` returned it for ``robot`` and ``start`` (these very objects)."""
    entry = _RESOLVED.get(id(spec))
    if entry is None or entry[0]() is not spec or entry[1] is not robot or entry[2] is not start:
        return None
    return entry[3]


def _remember(spec: MotionSpec, robot: RobotParams, start: Any,
              choices: tuple[Choice, ...]) -> tuple[MotionSpec, tuple[Choice, ...]]:
    """``(spec, choices)``, recorded for :func:`_resolved_before` while ``spec`` lives."""
    key = id(spec)
    _RESOLVED[key] = (weakref.ref(spec, lambda _ref: _RESOLVED.pop(key, None)), robot, start, choices)
    return spec, choices


def resolve(spec: MotionSpec, robot: RobotParams, start: Any = None) -> tuple[MotionSpec, tuple[Choice, ...]]:
    """``spec`` with the push and the spin's onset chosen by the rules above where the file left them out.

    Args:
        spec: the validated motion; robot: the planner's model; start: the measured takeoff
            state of a running jump (:class:`jumpcli.plan.reference.StartState`) or None.

    Returns:
        (the motion to plan, the choices made).

    Raises:
        InfeasibleError: no push within the robot's limits does the motion; the message names the limit.
    """
    from jumpcli.plan.reference import initial_com_height_m

    known = _resolved_before(spec, robot, start)
    if known is not None:
        return spec, known
    src = spec.source
    given = spec.given
    choices: list[Choice] = []
    if spec.is_running:
        spec, run_choices = _running_rules(spec)
        choices.extend(run_choices)
    for key, value in (("takeoff.knots", spec.takeoff.knots), ("takeoff.dt", spec.takeoff.dt_s)):
        if key not in given and "contacts" not in given:
            choices.append(Choice(key, value, f"the paper's takeoff horizon for a {spec.gait} takeoff "
                                              "(12 x 20 ms from a stand, 16 x 25 ms continuing a running gait)"))
    if "physics.f_max" not in given:
        choices.append(Choice("physics.f_max", spec.physics.f_max_n,
                              f"{robot.name}'s force bound: 0.92 of the least vertical force a leg holds in the static "
                              f"crouch within its torque limits ({float(np.min(robot.force_bound_crouch_n)):.0f} N), "
                              "to 5 N"))
    K, dt = spec.contacts.shape[0], spec.takeoff.dt_s
    T = K * dt
    m = robot.mass_kg
    terrain = spec.terrain
    fixed_feet = bool(spec.contacts[0].all()) and start is None
    if start is None:
        x_s, y_s = spec.nominal_start_xy_m
        z_g0 = terrain.height_m(x_s, y_s)
        if not math.isfinite(z_g0):
            raise InfeasibleError(f"{src}: terrain: the robot starts over a gap at ({x_s:g}, {y_s:g})")
        p0 = np.array([x_s, y_s, z_g0 + initial_com_height_m(spec, robot)])
        v0 = np.array([spec.initial.speed_mps, 0.0, 0.0])
    else:
        p0, v0 = np.asarray(start.com_pos_m, dtype=float), np.asarray(start.com_vel_mps, dtype=float)
        z_g0 = 0.0
    dx, dy = spec.landing.target_xy_m
    world = spec.landing_xy_world_m
    land_xy = p0[:2] + np.array([dx, dy]) if world is None else np.asarray(world, dtype=float)
    z_ground = terrain.height_m(float(land_xy[0]), float(land_xy[1]))
    if not math.isfinite(z_ground):
        raise InfeasibleError(f"{src}: landing.target: ({dx:g}, {dy:g}) m lands over a gap")
    z_td = p0[2] + spec.landing.target_dz_m if spec.landing.target_dz_m is not None else z_ground + robot.com_height_stand_m
    yaw_td = math.radians(spec.rotation.angle_deg) * float(spec.rotation.axis_body[2])

    # The highest apex any push reaches: every foot down at f_max over the legs' whole stroke, from
    # the start to the COM height at which the hips are a leg's reach above the feet.
    if fixed_feet:
        n0 = int(spec.contacts[0].sum())
        z_top = z_g0 + float(np.min(robot.leg_reach_max_m)) - float(np.mean(robot.hip_pos_body_m[:, 2]))
        stroke = max(z_top - float(p0[2]), 0.0)
        a_up = n0 * spec.physics.f_max_n / m - GRAVITY_MPS2
        apex_max = z_top + max(a_up, 0.0) * stroke / GRAVITY_MPS2
        if z_td > apex_max:
            raise InfeasibleError(
                f"{src}: landing.target: touchdown COM height {z_td:.3f} m is above the highest apex the legs can "
                f"push to, {apex_max:.3f} m (every foot at physics.f_max = {spec.physics.f_max_n:g} N over the "
                f"{stroke:.2f} m stroke from the start to full reach); lower the target")
    # The flight's landing pose holds no foot further than the landing leg length below its hip: a touchdown
    # height above that is one the feet never reach (h_hop_up's dz 0.4 m landed 28 % off, the feet down
    # 0.3 m lower and 6 cm further on).
    td_reach = robot.landing_leg_length_m - float(np.mean(robot.hip_pos_body_m[:, 2]))
    if z_td - z_ground > td_reach + 1e-9:
        raise InfeasibleError(
            f"{src}: landing.target: touchdown COM height {z_td - z_ground:.3f} m above the ground there (dz from the "
            f"start's {float(p0[2]) - z_g0:.3f} m) is more than the feet reach down, {td_reach:.3f} m (the landing pose "
            f"holds each foot at most the robot's {robot.landing_leg_length_m:.3f} m landing leg length below its "
            "hip); lower the target's dz")
    # Nor below half the trunk's height: there the trunk's collision box reaches the ground before any foot lands
    # (a dz of -0.25 m from a Mini Cheetah's crouch asked for a touchdown 4 cm below the ground, and the flight's
    # landing pose, which needs a COM above the ground, failed with a math domain error).
    td_floor = 0.5 * float(robot.trunk_box_m[2])
    if z_td - z_ground <= td_floor:
        raise InfeasibleError(
            f"{src}: landing.target: touchdown COM height {z_td - z_ground:.3f} m above the ground there (dz from the "
            f"start's {float(p0[2]) - z_g0:.3f} m) is not above half the trunk's height, {td_floor:.3f} m (the trunk "
            "would reach the ground before the feet); raise the target's dz")
    gamma_fixed = "reference.gamma" in given
    f_max, mu = spec.physics.f_max_n, spec.physics.mu
    n_down = spec.contacts.sum(axis=1)
    gamma_fmax = gamma_max(spec, robot)
    if gamma_fixed:
        gammas = np.array([spec.reference.gamma])
    else:
        g0 = RUNNING_GAMMA_MIN if spec.is_running else ReferenceParams.gamma
        # On the step's grid exactly (rounded to 1e-9: the values a plan file records and reloads).
        gammas = np.round(np.arange(g0, max(gamma_fmax, g0) + 1e-9, GAMMA_STEP), 9)
    cand = _candidates(spec, robot, p0, v0, land_xy, z_td, gammas)

    fall = landing_fall_m()
    axis = np.asarray(spec.rotation.axis_body, dtype=float)
    theta = math.radians(spec.rotation.angle_deg)
    I_axis = float(axis @ robot.inertia_body_kgm2 @ axis)
    onset_fixed = "rotation.onset" in given
    # The landing stops the spin with all four feet down carrying the robot's weight between them.
    land_cap = float(torque_capacity_nm(axis, np.array(robot.weight_n), np.array(N_FEET), robot, f_max, mu))
    tilt_allow = math.radians(LANDING_SPIN_TILT_FRACTION * UPRIGHT_TILT_MAX_DEG)
    spin_max = math.sqrt(2.0 * land_cap / I_axis * tilt_allow)
    start_xy = p0[:2]

    hip_h0 = float(p0[2]) - z_g0 + float(np.mean(robot.hip_pos_body_m[:, 2]))
    reach_h = math.sqrt(max(float(np.min(robot.leg_reach_max_m)) ** 2 - hip_h0 ** 2, 0.0))
    feet0 = np.array([p0[0], p0[1], z_g0])        # from a stand, the feet's point under the COM (the liftoff's reach)
    # Where the feet leave the ground (build_reference's start feet: under the level hips, or the measured ones).
    footholds = stance_footholds_xy_m(spec, start.feet_m if start is not None else p0[:2] + robot.hip_pos_body_m[:, :2])
    failures: list[str] = []
    for g in range(len(gammas)):
        gamma = float(gammas[g])
        why: list[str] = []
        T_f = float(cand.flight_s[g])
        if not math.isfinite(T_f) or cand.apex_m[g] < z_td + (0.0 if gamma_fixed else fall):
            why.append(f"its apex {cand.apex_m[g]:.2f} m does not fall {fall:.2f} m onto the touchdown COM height "
                       f"{z_td:.2f} m")
            failures.append("; ".join(why))
            continue
        force = cand.force_n[g]
        fz_foot = np.where(n_down > 0, force / np.maximum(n_down, 1), 0.0)
        if (fz_foot > f_max + 1e-9).any():
            why.append(f"the push needs {fz_foot.max():.0f} N per foot, beyond physics.f_max = {f_max:g} N")
        a_xy = (cand.v_lo[g, :2] - v0[:2]) / T
        imp_xy = m * np.abs(a_xy) * dt * float((n_down > 0).sum())
        imp_z = float(force.sum()) * dt
        if imp_xy.max() > mu * imp_z:
            why.append(f"it needs a horizontal push {imp_xy.max() / imp_z:.2f} x the vertical one, beyond "
                       f"physics.mu = {mu:g}")
        if fixed_feet:
            # The feet stay where they are until liftoff, and the hips are at least as high as at
            # the start: the COM travels at most as far as the legs reach horizontally from there.
            travel = float(np.linalg.norm(cand.p_lo[g, :2] - p0[:2]))
            if travel > reach_h:
                why.append(f"the COM travels {travel:.2f} m while the feet are down, beyond the legs' "
                           f"{reach_h:.2f} m of horizontal reach")
        onset = spec.rotation.onset
        share = 0.0                  # the chosen onset's share of the stance feet's torque
        if abs(theta) > 1e-9:
            k0_fixed = min(int(round(spec.rotation.onset * K)), K - 1)
            k0_range = [k0_fixed] if onset_fixed else range(min(int(round(ONSET_MAX * K)), K - 2), -1, -1)
            # The least capacity from each interval to liftoff (the capacity is per interval: one evaluation
            # serves every onset tried).
            cap_from = np.minimum.accumulate(torque_capacity_nm(axis, force, n_down, robot, f_max, mu)[::-1])[::-1]
            chosen, share = _latest_onset(theta, K, dt, T_f, I_axis, cap_from, k0_range, onset_fixed)
            if chosen is None:
                why.append(f"the stance feet cannot build up the spin (from its best onset it needs {share:.2f} x "
                           f"their torque)")
            else:
                onset = chosen[0] / K
                if abs(chosen[1]) > spin_max and not gamma_fixed:
                    why.append(f"it lifts off spinning at {abs(chosen[1]):.1f} rad/s, more than the "
                               f"{spin_max:.1f} rad/s the landing can stop")
        # The reference's flight and, from a stand, the one from the liftoff the legs reach (liftoff_within_reach: the
        # optimised flight's near neighbour, which raise_push_for_clearance tests after the solve: a push whose
        # reachable flight fails would be solved twice).
        clear = None if why else flight_clearance_problem(spec, robot, cand.p_lo[g], cand.v_lo[g], T_f, start_xy, land_xy,
                                                          footholds)
        # From a stand only. A running takeoff's reference also lifts off far above the legs' reach (g014_run_hurdle's
        # at 0.47 m, its optimised one at 0.26 m, the hips l_max from its last stance's feet), but its optimised liftoff
        # is not the reachable point towards the reference's: it is further forward, lower and steeper (at push 0.4:
        # (2.92, 0.26) m at (1.91, 1.92) m/s, that point (2.87, 0.29) m at (2.34, 1.73) m/s); flown from that point
        # (the feet guessed as the reference does) the hurdle is cleared from 0.425 where the optimised flight needs 0.5.
        if not why and clear is None and fixed_feet:
            clear = flight_clearance_problem(
                spec, robot, *liftoff_within_reach(cand.p_lo[g], cand.v_lo[g], T_f, feet0, robot, land_xy, z_td),
                start_xy, land_xy, footholds)
        if clear and not gamma_fixed:
            why.append(clear)
        # The feet land where the tracker's landing pose puts them (its capture step of this flight's touchdown
        # velocity: from a stand, the liftoff the legs reach), else stepped onto the landing patch from there.
        # Asked last (of the push that meets the rest: one evaluation, not one per push tried).
        footprint = None
        if (not why or gamma_fixed) and (terrain.boxes or terrain.gaps):
            v_td = (liftoff_within_reach(cand.p_lo[g], cand.v_lo[g], T_f, feet0, robot, land_xy, z_td)[1]
                    if fixed_feet else cand.v_lo[g])
            landing_feet = landing_feet_offsets_m(robot, yaw_td, v_td[:2], z_td - z_ground)
            footprint = _landing_footprint_problem(spec, robot, land_xy, z_ground, landing_feet)
        if footprint and landing_foot_steps_m(spec, robot, land_xy, z_ground, landing_feet, land_xy - p0[:2]) is None:
            footprint += (f", and stepped towards the COM by up to {1.0 - LANDING_FRICTION_FRACTION:.1f} of its "
                          "distance from it the foot is still off the landing patch")
            if gamma_fixed:
                raise InfeasibleError(f"{src}: landing.target: {footprint}; move the target clear of the edge")
            why.append(footprint)
        if why and not gamma_fixed:
            failures.append("; ".join(why))
            continue
        if not gamma_fixed:
            choices.append(Choice("reference.gamma", float(gamma),
                                  "the least push from the paper's 0.45 whose flight falls onto the landing, "
                                  "clears the terrain and lands a spin the landing stops"
                                  + (f" ({g} steps up)" if g else "")))
        new_ref = dataclasses.replace(spec.reference, gamma=gamma)
        new_rot = spec.rotation
        if abs(theta) > 1e-9 and not onset_fixed:
            new_rot = dataclasses.replace(spec.rotation, onset=onset)
            choices.append(Choice("rotation.onset", float(onset),
                                  "the latest onset whose spin-up needs at most half the stance feet's torque"
                                  + ("" if share <= SPIN_TORQUE_FRACTIONS[0] else
                                     f"; none does at this push: the latest within all of it ({share:.2f})")))
        return _remember(dataclasses.replace(spec, reference=new_ref, rotation=new_rot), robot, start,
                         tuple(choices))
    least = failures[0] if failures else "no push fits"
    most = failures[-1] if failures else "no push fits"
    detail = (f"at the paper's push (reference.gamma {float(gammas[0]):.2f}) {least}"
              + (f"; at the strongest physics.f_max allows (reference.gamma {float(gammas[-1]):.2f}) {most}"
                 if len(failures) > 1 else ""))
    # When the strongest push fails on the spin alone, the turn is what to change.
    field = ("rotation.angle_deg" if failures and all("spin" in why for why in most.split("; "))
             else "landing.target")
    raise InfeasibleError(f"{src}: {field}: no push within the robot's limits does this motion: {detail}"
                          + _near_edge_note(spec, robot, footholds, most))


def _near_edge_note(spec: MotionSpec, robot: RobotParams, footholds_xy_m: np.ndarray | None, failure: str) -> str:
    """For a refusal whose strongest push's ``failure`` is a box the feet pass too low over, with that box's near edge
    ahead of the feet at the start (``footholds_xy_m`` (4, 2), world; None: a running takeoff): how far ahead, and
    what works; else "". A box that close is met by the feet right after liftoff, before they rise over it (a Go1
    onto a 0.19 m box 0.04 m ahead of its front feet, forced to pushes of 0.8 and 0.95: a front foot struck its edge
    20 ms after liftoff both times; 0.09 m ahead, a 0.2 m box lands)."""
    if footholds_xy_m is None:
        return ""
    front_x = float(np.max(np.asarray(footholds_xy_m)[:, 0])) + robot.foot_radius_m
    for j, b in enumerate(spec.terrain.boxes):
        if f"too low over {b.kind} {b.name!r}" in failure and b.min_m[0] > front_x:
            # The file's boxes come first, platforms then hurdles, each in its list's order (motion.py's terrain).
            field = f"terrain.{b.kind}s[{sum(bb.kind == b.kind for bb in spec.terrain.boxes[:j])}]"
            return (f" (its near edge, x = {b.min_m[0]:g} m, is {b.min_m[0] - front_x:.2f} m ahead of the front feet "
                    f"at the start: they meet it before they can rise over it; try {field} and the target further "
                    "ahead)")
    return ""


def apply_choices(spec: MotionSpec, choices: tuple[Choice, ...]) -> MotionSpec:
    """``spec`` with recorded choices put back (a plan file's motion text plus its choices is the planned motion)."""
    updates: dict[str, dict[str, Any]] = {}
    fields = {"reference.gamma": ("reference", "gamma"), "reference.beta": ("reference", "beta"),
              "rotation.onset": ("rotation", "onset"), "tracking.pos": ("tracking", "pos"),
              "tracking.vel": ("tracking", "vel"), "tracking.omega": ("tracking", "omega")}
    # Chosen when the motion file is read (they shape its contact schedule): checked, not applied.
    read = {"takeoff.knots": spec.takeoff.knots, "takeoff.dt": spec.takeoff.dt_s, "physics.f_max": spec.physics.f_max_n}
    for c in choices:
        if c.key in read:
            if not math.isclose(float(c.value), float(read[c.key]), rel_tol=0.0, abs_tol=1e-12):
                raise ValueError(f"{c.key} was {c.value}, the motion text gives {read[c.key]}")
            continue
        if c.key not in fields:
            raise ValueError(f"unknown choice key {c.key!r}")
        section, name = fields[c.key]
        updates.setdefault(section, {})[name] = float(c.value)
    out = spec
    for section, values in updates.items():
        out = dataclasses.replace(out, **{section: dataclasses.replace(getattr(out, section), **values)})
    return out


def raise_push_for_clearance(plan: Any, robot: RobotParams, measured: tuple[tuple[float, float], ...] = ()
                             ) -> tuple[MotionSpec, tuple[Choice, ...], tuple[tuple[float, float], ...]] | None:
    """For a plan whose optimised flight does not clear the terrain (:func:`flight_clearance_problem` on its
    predicted liftoff): the motion with the push its shortfall asks for, the choices updated, and ``measured``
    with this plan's (push, shortfall m) added (pass it back with the raised plan); None if it clears, or if the
    file set ``reference.gamma`` (the user's push stands).

    The rule (each raise is a whole plan, so the push is raised by what the measured shortfall needs, not a step
    at a time): the optimised flight's worst shortfall (:func:`flight_clearance_shortfall_m`) over its loss per
    unit of push, in :data:`GAMMA_STEP` steps (at least one, at most to the strongest push f_max allows). The loss
    per unit of push: after the first plan, the reference flight's (its shortfall at this push and a step up), which
    lifts faster than the optimised one (by 1.3-2 times on the running draws that raise), rounded up; then the
    secant of the last two plans, rounded to the nearest step: the shortfall falls faster at each step up
    (s9001_g046_run_hurdle's from its nominal start, Mini Cheetah: 3.4, 4.2, 4.9, 5.3 cm a step from 0.4), so
    the secant asks for more than the next step needs (rounded up, it asked for a step past the least push that
    clears on two of the twelve plans of runs4's and the generalisation suite's running draws that raise,
    nominal or triggered, either robot; to the nearest, on none, g014_run_hurdle's nominal plan taking a raise
    more). A flight that comes down with a foot over a box is too low there at the touchdown height whatever the
    push (its shortfall is recorded as nan): raised a step, since the optimiser's takeoff at a stronger push may
    come down elsewhere (trot_hurdle's nominal at 0.5 m/s lands 0.21 m short onto the hurdle at 0.4 and 0.425,
    0.08 m off and clear at 0.45). So is a plan whose takeoff still folds a knee below the ground at a touchdown
    because moving its footholds back would bring the flight down lower over the terrain (``plan.knee_folded``:
    :attr:`jumpcli.plan.trajopt.TrajOptSolution.knee_folded`), clear or not.

    Raises:
        InfeasibleError: the push is already at the force bound's limit; a raise did not lift the flight (its
            shortfall did not shrink); :data:`PUSH_RAISES_MAX` raises did not clear it, or
            :data:`DOWN_ON_BOX_RAISES` left it down on a box or its knee folded.
    """
    spec, pr = plan.spec, plan.prediction
    start_xy = np.asarray(plan.X[0, :2], dtype=float)
    land_xy = np.asarray(plan.target_landing_m[:2], dtype=float)
    footholds = stance_footholds_xy_m(spec, plan.reference.feet0_world_m)
    if not spec.terrain.boxes:
        return None
    short = _clearance_short_m(spec, robot, pr.liftoff_com_pos_m, pr.liftoff_com_vel_mps, pr.flight_time_s,
                               start_xy, land_xy, footholds)
    problem = _clearance_phrase(spec, short)
    folded = bool(getattr(plan, "knee_folded", False))
    if (problem is None and not folded) or "reference.gamma" in spec.given:
        return None
    gamma0 = spec.reference.gamma
    # Coming down with a foot over a box, the feet are too low at the touchdown height whatever the push: that
    # shortfall is not one a push lifts (recorded as nan), and the push is raised a step (the optimiser's takeoff
    # at a stronger push may come down elsewhere). So is a takeoff whose knee still folds below the ground at a
    # touchdown because moving its footholds back would bring the flight down lower over the terrain
    # (jumpcli.plan.trajopt's knee rule): the optimiser's takeoff at a stronger push may not fold it (trot_hurdle's
    # nominal plan at 0.5 m/s folds it at 0.4 and 0.425; at 0.45 the knee rule moves no foothold and the flight clears).
    down_on_box = bool(short[-1].max() > 0.0)
    a_step = down_on_box or folded
    short_m = math.nan if a_step else float(short.max())
    src = f"{spec.source}: landing.target: the optimised takeoff at reference.gamma {gamma0:.3f}"
    measured = tuple(measured) + ((float(gamma0), short_m),)
    if len(measured) > PUSH_RAISES_MAX or (a_step and sum(math.isnan(d) for _, d in measured) > DOWN_ON_BOX_RAISES):
        b = spec.terrain.boxes[int(np.argmax(short[-1]))]
        what = (f"comes down with a foot over {b.kind} {b.name!r}, {short[-1].max():.2f} m too low at touchdown"
                if down_on_box else problem if problem is not None else
                "folds a knee below the ground at a touchdown (footholds moved back to clear it bring the flight "
                "down lower over the terrain)")
        raise InfeasibleError(f"{src}: {what}, after {len(measured) - 1} raises of the push from {measured[0][0]:.3f}")
    lift = math.nan                                     # how much less short the flight is per unit of push, m
    if not a_step and len(measured) >= 2 and math.isfinite(measured[-2][1]):
        (g_a, d_a), (g_b, d_b) = measured[-2:]
        lift = (d_a - d_b) / (g_b - g_a)
        if not lift > 0.0:
            raise InfeasibleError(f"{src}: {problem}; raising the push from {g_a:.3f} did not lift the flight "
                                  f"(short by {d_a:.3f} m there, {d_b:.3f} m here)")
    elif not a_step:
        lift = _reference_lift_per_push(spec, robot, plan.reference, start_xy, land_xy, footholds)
    gamma_top = gamma_max(spec, robot)
    need = short_m / (lift * GAMMA_STEP) if lift > 0.0 else 1.0           # steps of the push
    # Rounded up from the reference's lift (it overestimates the optimised flight's), to the nearest step from the
    # secant's (it underestimates the next step's: the shortfall falls faster at each step).
    secant = len(measured) >= 2 and math.isfinite(measured[-2][1])
    steps = max(1, math.floor(need + 0.5) if secant else math.ceil(need - 1e-9))
    gamma = round(gamma0 + steps * GAMMA_STEP, 9)
    if gamma > gamma_top + 1e-9:
        if round(gamma0 + GAMMA_STEP, 9) > gamma_top + 1e-9:
            raise InfeasibleError(f"{spec.source}: landing.target: the optimised takeoff at the strongest push f_max "
                                  f"allows (reference.gamma {gamma0:.2f}): {problem}")
        gamma = round(gamma0 + math.floor((gamma_top + 1e-9 - gamma0) / GAMMA_STEP) * GAMMA_STEP, 9)
    rule = ("the least push from the paper's 0.45 whose reference flight falls onto the landing, clears the terrain "
            "and lands a spin the landing stops, raised by what the optimised flight's shortfall over the terrain "
            "asks for")
    choices = tuple(c for c in plan.choices if c.key != "reference.gamma") + (
        Choice("reference.gamma", float(gamma), rule),)
    return dataclasses.replace(spec, reference=dataclasses.replace(spec.reference, gamma=gamma)), choices, measured


def _reference_lift_per_push(spec: MotionSpec, robot: RobotParams, ref: Any, start_xy: np.ndarray,
                             land_xy: np.ndarray, footholds: np.ndarray | None) -> float:
    """How much less short of the terrain (:func:`flight_clearance_shortfall_m`) the reference flight of ``ref``
    (the motion's push) is per unit of push, m, over one :data:`GAMMA_STEP` up (nan where it passes over no box
    at either push)."""
    g0 = spec.reference.gamma
    cand = _candidates(spec, robot, ref.x0[0:3], ref.x0[6:9], np.asarray(ref.target_com_world_m[:2], dtype=float),
                       float(ref.target_com_world_m[2]), np.array([g0, g0 + GAMMA_STEP]))
    d = [flight_clearance_shortfall_m(spec, robot, cand.p_lo[g], cand.v_lo[g], float(cand.flight_s[g]), start_xy,
                                      land_xy, footholds) if math.isfinite(float(cand.flight_s[g])) else -math.inf
         for g in range(2)]
    if not all(math.isfinite(x) for x in d):
        return math.nan
    return (d[0] - d[1]) / GAMMA_STEP
