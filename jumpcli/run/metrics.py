"""Landing metrics and success of a tracking rollout, from its per-tick record alone.

Everything here is plain numpy on the arrays a rollout stores (:class:`jumpcli.run.rollout.Rollout`),
so a saved or replayed rollout is scored exactly like a fresh one. Events come from
contact, never from the clock:

- liftoff: the first control tick at or after the start of takeoff with no foot in contact;
- touchdown: the first tick after liftoff with a foot in contact while the COM descends
  (a foot brushing the ground on the way up is not a landing).

Times are measured from the start of takeoff (the plan's t = 0), as the plan's own
liftoff time is. World frame, SI units.

Success (issue 3): the robot left the ground, touched down, its trunk touched nothing, no
part of it struck an obstacle during takeoff or flight (a hurdle, a platform's edge, a gap's
wall or floor: :meth:`jumpcli.sim.simulation.Simulation.obstacle_strikes`), it touched down on
the landing surface (the flat patch of terrain holding the target, ``landing_region``: past
a gap's or a hurdle's far side, on a platform's top), and :data:`SETTLED_AFTER_S` after
touchdown it is upright (the trunk's z axis within :data:`UPRIGHT_TILT_MAX_DEG` of the
world's, i.e. gravity within that angle of the trunk's -z) with its COM above the support
polygon of the feet in contact (its xy inside their convex hull, or within
:data:`SUPPORT_MARGIN_M` of it).

``failures`` are in the order they happened (the tick each was seen at: a contact when it
began, a missed landing surface at touchdown, the posture at the judgement, what never
happened at the end of the record); ``failure_reason`` is the first, one line.

Leg contact with the ground (a thigh or shank touching it) does not fail a run, as the
issue's criterion names the trunk, but it is scored apart (``leg_contact``,
``leg_contact_time_s``) and listed in ``warnings``; so is an obstacle touched after
touchdown. The usual case is the tip of a shank: the shank's capsule ends 3 cm above the
foot sphere's centre, and on a hard touchdown (2-3 m/s, flips) the foot sinks about that far
into MuJoCo's soft ground contact (solref 0.02 s) before the contact holds.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from jumpcli.constants import GRAVITY_WORLD_MPS2, SETTLED_AFTER_S, UPRIGHT_TILT_MAX_DEG

__all__ = [
    "JUMP_DISTANCE_MIN_M",
    "SETTLED_AFTER_S",
    "SUPPORT_MARGIN_M",
    "UPRIGHT_TILT_MAX_DEG",
    "Events",
    "TrackMetrics",
    "compute_metrics",
    "find_events",
    "support_distance_m",
]

# landing_error_pct is left out (None) below this planned horizontal jump distance.
JUMP_DISTANCE_MIN_M: float = 0.05
# "Above the support": inside the feet's convex hull or at most this far outside it.
SUPPORT_MARGIN_M: float = 0.02


@dataclass(frozen=True)
class Events:
    """Tick indices (into the rollout's arrays) of the phase events; None if it did not happen."""

    takeoff_start: int
    liftoff: int | None
    touchdown: int | None
    settled: int | None   # touchdown + SETTLED_AFTER_S, if the record reaches it


def find_events(foot_contact: np.ndarray, com_vel_z_mps: np.ndarray, takeoff_start: int,
                ctrl_dt_s: float, liftoff_after: int | None = None) -> Events:
    """Liftoff, touchdown and judgement ticks from the (n, 4) contact flags and the (n,) COM vertical speed.

    Touchdown is the first foot contact after liftoff while the COM is coming down: a foot
    that brushes the ground on the way up (a flip's feet swinging past it) is not a landing.
    ``liftoff_after`` (default ``takeoff_start``): the first tick a liftoff may be seen at; a
    running takeoff passes through instants with no foot down (a trot's diagonals changing
    over) before its last planned touchdown.
    """
    contact_any = np.asarray(foot_contact, dtype=bool).any(axis=1)
    n = len(contact_any)
    first = takeoff_start if liftoff_after is None else max(int(liftoff_after), takeoff_start)
    airborne = np.flatnonzero(~contact_any[first:])
    liftoff = int(airborne[0]) + first if airborne.size else None
    touchdown = None
    if liftoff is not None:
        falling = np.asarray(com_vel_z_mps, dtype=float)[liftoff:] < 0.0
        down = np.flatnonzero(contact_any[liftoff:] & falling)
        touchdown = int(down[0]) + liftoff if down.size else None
    settled = None
    if touchdown is not None:
        k = touchdown + int(round(SETTLED_AFTER_S / ctrl_dt_s))
        settled = k if k < n else None
    return Events(takeoff_start=takeoff_start, liftoff=liftoff, touchdown=touchdown, settled=settled)


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (monotone chain) of (k, 2) points; collinear points dropped."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else min(max(float((p - a) @ ab) / denom, 0.0), 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


def support_distance_m(com_xy: np.ndarray, feet_xy: np.ndarray) -> float:
    """Distance, m, of ``com_xy`` (2,) outside the convex hull of ``feet_xy`` (k, 2); 0 inside, inf if k = 0."""
    p = np.asarray(com_xy, dtype=float).reshape(2)
    hull = _convex_hull(np.asarray(feet_xy, dtype=float).reshape(-1, 2))
    if len(hull) == 0:
        return math.inf
    if len(hull) == 1:
        return float(np.linalg.norm(p - hull[0]))
    if len(hull) == 2:
        return _segment_distance(p, hull[0], hull[1])
    edges = np.roll(hull, -1, axis=0) - hull
    rel = p - hull
    inside = np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0.0)
    if inside:
        return 0.0
    return min(_segment_distance(p, hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull)))


def _vec(a: np.ndarray | None) -> tuple[float, ...] | None:
    return None if a is None else tuple(float(x) for x in np.ravel(a))


@dataclass(frozen=True)
class TrackMetrics:
    """How a rollout went. Vectors are tuples (world frame); None where the event never happened.

    Attributes:
        status: "ok", "diverged" when the simulation blew up, "controller_failed" when a plugin's
            controller raised or returned an unusable command (the run ended there).
        success: see the module docstring; ``failures`` lists what went wrong, in the order it
            happened (empty on success); ``failure_reason`` the first of them (None on success).
        left_ground, touched_down: the events happened.
        warnings: what was not right but does not fail the run (leg contact with the ground,
            an obstacle touched after touchdown).
        body_contact: some robot geom other than a foot touched the terrain during the run
            (up to the judgement tick); trunk_contact: the trunk did (a failure);
            leg_contact: a thigh or shank did (a warning). *_time_s: the first such tick,
            since the start of takeoff (None if none).
        upright: trunk tilt within UPRIGHT_TILT_MAX_DEG at touchdown + SETTLED_AFTER_S;
            ``tilt_deg`` the tilt then.
        com_over_support: COM xy within SUPPORT_MARGIN_M of the contact feet's hull then;
            ``support_distance_m`` its distance outside the hull (0 inside; None with no foot down).
        obstacle_strikes: each obstacle struck during takeoff or flight, once: what, where, when.
        landing_surface_miss_m: how far the touchdown COM was outside the landing surface
            (0 on it; None without touchdown or when the target's patch is unbounded).
        liftoff_time_s, touchdown_time_s: since the start of takeoff.
        touchdown_com_m: COM at the touchdown tick; target_landing_m the plan's landing COM.
        landing_error_m: touchdown_com_m - target_landing_m; landing_error_horizontal_m its xy norm.
        jump_distance_m: planned horizontal distance (target - start COM).
        landing_error_pct: 100 * horizontal error / jump distance, None below JUMP_DISTANCE_MIN_M.
        liftoff_velocity_mps: COM velocity at the liftoff tick. liftoff_velocity_error_mps: it less the plan's
            liftoff velocity, the two compared at one instant: the realised one carried by ballistic flight
            (gravity alone) from the realised liftoff to the planned one, so that a liftoff a few ticks off
            the plan's is not read as gravity's 9.81 m/s^2 times the gap (m/s, world frame).
        max_orientation_error_deg: largest geodesic angle between the trunk and the plan over takeoff.
        torque_saturation_ticks: takeoff ticks with at least one motor command clipped;
            torque_saturation_ticks_total over the whole run.
        qp_failures: takeoff ticks whose QP failed (planned forces used instead).
        tick_time_us_median, tick_time_us_p99: wall time of a takeoff tick (state in, torques
            out: observation, controller, QP, force-to-torque mapping), microseconds.
        sim_time_s, wall_time_s: simulated and wall-clock duration of the rollout;
            real_time_factor = sim_time_s / wall_time_s (> 1 is faster than real time).
    """

    status: str
    success: bool
    failures: tuple[str, ...]
    failure_reason: str | None
    warnings: tuple[str, ...]
    left_ground: bool
    touched_down: bool
    body_contact: bool
    trunk_contact: bool
    leg_contact: bool
    trunk_contact_time_s: float | None
    leg_contact_time_s: float | None
    upright: bool | None
    tilt_deg: float | None
    com_over_support: bool | None
    support_distance_m: float | None
    obstacle_strikes: tuple[str, ...]
    landing_surface_miss_m: float | None
    liftoff_time_s: float | None
    touchdown_time_s: float | None
    touchdown_com_m: tuple[float, ...] | None
    target_landing_m: tuple[float, ...]
    landing_error_m: tuple[float, ...] | None
    landing_error_horizontal_m: float | None
    jump_distance_m: float
    landing_error_pct: float | None
    liftoff_velocity_mps: tuple[float, ...] | None
    liftoff_velocity_error_mps: tuple[float, ...] | None
    max_orientation_error_deg: float | None
    torque_saturation_ticks: int
    torque_saturation_ticks_total: int
    qp_failures: int
    tick_time_us_median: float | None
    tick_time_us_p99: float | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float | None

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists, non-finite floats None)."""
        def clean(v: Any) -> Any:
            if isinstance(v, tuple):
                return [clean(x) for x in v]
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v
        return {k: clean(v) for k, v in asdict(self).items()}


def compute_metrics(*, status: str, ctrl_dt_s: float, takeoff_start: int, foot_contact: np.ndarray,
                    body_contact: np.ndarray, com_pos_m: np.ndarray, com_vel_mps: np.ndarray,
                    trunk_contact: np.ndarray | None = None,
                    R_world_body: np.ndarray, feet_m: np.ndarray, orientation_error_deg: np.ndarray,
                    saturated_joints: np.ndarray, qp_failed: np.ndarray, tick_time_us: np.ndarray,
                    target_landing_m: np.ndarray, start_com_m: np.ndarray, planned_liftoff_vel_mps: np.ndarray,
                    wall_time_s: float, planned_liftoff_time_s: float | None = None, liftoff_after: int | None = None,
                    support_window_ticks: int = 0, strike: np.ndarray | None = None,
                    strike_pos_m: np.ndarray | None = None, strike_labels: tuple[str, ...] = (),
                    landing_region: dict[str, Any] | None = None, no_jump_reason: str | None = None,
                    status_message: str = "") -> TrackMetrics:
    """Score a rollout from its per-tick arrays (n ticks; shapes as in :class:`jumpcli.run.rollout.Rollout`).

    ``trunk_contact`` None (a record without it): every non-foot contact counts as the trunk's.
    ``planned_liftoff_time_s``: the plan's liftoff, s since the start of takeoff, at which the liftoff
    velocities are compared (None: each at its own liftoff).
    ``liftoff_after``: see :func:`find_events`. ``support_window_ticks`` > 0 (a running jump
    whose gait runs on after landing): the support judged 1 s after touchdown is that of the
    feet down at any tick of the last ``support_window_ticks`` (a gait cycle: a trot or a
    bound has two feet down at a time), not only at the judgement tick, about the COM's mean
    over the ticks of that cycle with a foot down (a pronk's flight phase carries the COM past
    its last footholds). ``strike`` (n,),
    ``strike_pos_m`` (n, 3), ``strike_labels``: the obstacle strikes per tick (None: none
    recorded). ``landing_region``: the landing surface
    (:meth:`jumpcli.plan.terrain.SupportPatch.as_dict`); None: anywhere. ``no_jump_reason``: why
    the run ended before a jump was tried (a running jump the trigger refused), named instead
    of "never left the ground". ``status_message``: why a run that is not "ok" ended; a
    "controller_failed" run's first failure is "controller failed: " and it.
    """
    foot_contact = np.asarray(foot_contact, dtype=bool)
    n = len(foot_contact)
    ev = find_events(foot_contact, np.asarray(com_vel_mps)[:, 2], takeoff_start, ctrl_dt_s, liftoff_after)
    target = np.asarray(target_landing_m, dtype=float)
    start = np.asarray(start_com_m, dtype=float)
    distance = float(np.linalg.norm(target[:2] - start[:2]))
    # (tick it was seen at, message): sorted into the order things went wrong.
    failed: list[tuple[int, str]] = []
    end = max(n - 1, 0)
    if status == "controller_failed":
        failed.append((end, f"controller failed: {status_message}"))
    elif status != "ok":
        failed.append((end, f"simulation {status}"))

    def since_takeoff(k: int) -> float:
        return (k - takeoff_start) * ctrl_dt_s

    liftoff_time = liftoff_vel = liftoff_vel_err = None
    if ev.liftoff is not None:
        liftoff_time = since_takeoff(ev.liftoff)
        liftoff_vel = com_vel_mps[ev.liftoff]
        liftoff_vel_err = liftoff_vel - np.asarray(planned_liftoff_vel_mps, dtype=float)
        if planned_liftoff_time_s is not None:
            # Airborne between the two liftoffs (whichever comes first), the COM falls freely.
            liftoff_vel_err = liftoff_vel_err + GRAVITY_WORLD_MPS2 * (float(planned_liftoff_time_s) - liftoff_time)
    elif no_jump_reason:
        failed.append((end, f"no jump: {no_jump_reason}"))
    else:
        failed.append((end, "never left the ground"))

    touchdown_time = td_com = err = err_h = pct = miss = None
    if ev.touchdown is not None:
        touchdown_time = since_takeoff(ev.touchdown)
        td_com = com_pos_m[ev.touchdown]
        err = td_com - target
        err_h = float(np.linalg.norm(err[:2]))
        pct = 100.0 * err_h / distance if distance >= JUMP_DISTANCE_MIN_M else None
        if landing_region is not None:
            miss, where = _landing_miss(td_com[:2], landing_region)
            if miss > 0.0:
                failed.append((ev.touchdown, f"touched down {where} at t = {touchdown_time:.3f} s "
                                             f"(COM at x = {td_com[0]:.2f}, y = {td_com[1]:.2f} m)"))
    elif ev.liftoff is not None:
        failed.append((end, f"never touched down: no foot came down in the "
                            f"{(end - ev.liftoff) * ctrl_dt_s:.2f} s after liftoff"))

    last = ev.settled if ev.settled is not None else n - 1
    body = np.asarray(body_contact, dtype=bool)[:last + 1]
    trunk = body if trunk_contact is None else np.asarray(trunk_contact, dtype=bool)[:last + 1]
    leg = body & ~trunk
    warnings: list[tuple[int, str]] = []
    touched_body = bool(body.any())
    trunk_time = leg_time = None
    if trunk.any():
        k = int(np.flatnonzero(trunk)[0])
        trunk_time = since_takeoff(k)
        landed_on_it = ev.liftoff is not None and k > ev.liftoff and (ev.touchdown is None or k < ev.touchdown)
        failed.append((k, f"the trunk touched the terrain at t = {trunk_time:.3f} s"
                          + (" before any foot (it landed on its trunk)" if landed_on_it else "")))
    if leg.any():
        k = int(np.flatnonzero(leg)[0])
        leg_time = since_takeoff(k)
        warnings.append((k, f"a leg (thigh or shank) touched the terrain at t = {leg_time:.3f} s"))

    strikes: list[str] = []
    if strike is not None and len(strike):
        struck = np.asarray(strike)[:last + 1]
        pos = np.asarray(strike_pos_m)
        # During takeoff and flight, and at the touchdown tick itself (landing on an obstacle), a
        # strike fails the run; after touchdown it is a warning.
        air_end = ev.touchdown + 1 if ev.touchdown is not None else last + 1
        for label_index in dict.fromkeys(struck[struck >= 0].tolist()):
            ticks = np.flatnonzero(struck == label_index)
            label = strike_labels[label_index] if label_index < len(strike_labels) else "an obstacle was struck"
            in_air = ticks[(ticks >= takeoff_start) & (ticks < air_end)]
            if in_air.size:
                k = int(in_air[0])
                phase = ("takeoff" if ev.liftoff is None or k < ev.liftoff
                         else "at touchdown" if k == ev.touchdown else "flight")
                msg = (f"{label} at x = {pos[k, 0]:.2f} m, t = {since_takeoff(k):.3f} s ({phase}, "
                       f"{in_air.size * ctrl_dt_s * 1e3:.0f} ms in contact)")
                strikes.append(msg)
                failed.append((k, msg))
            after = ticks[ticks >= air_end]
            if after.size and not in_air.size:
                k = int(after[0])
                warnings.append((k, f"after touchdown: {label} at x = {pos[k, 0]:.2f} m, "
                                    f"t = {since_takeoff(k):.3f} s"))

    upright = tilt = over = support = None
    if ev.settled is not None:
        zb = np.asarray(R_world_body[ev.settled])[:, 2]
        tilt = math.degrees(math.acos(min(max(float(zb[2]), -1.0), 1.0)))
        upright = tilt <= UPRIGHT_TILT_MAX_DEG
        window = slice(max(ev.settled - int(support_window_ticks), 0), ev.settled + 1)
        contact_window = np.asarray(foot_contact[window], dtype=bool)
        down_ticks = contact_window.any(axis=1)
        if down_ticks.any():
            # A gait running on carries the COM past the feet of its last stance in every flight phase: its
            # balance is where the COM was while feet were down, on average over the cycle, against those
            # feet (standing, the window is the one tick).
            com_xy = np.mean(np.asarray(com_pos_m)[window, :2][down_ticks], axis=0)
            support = support_distance_m(com_xy, np.asarray(feet_m[window])[contact_window][:, :2])
            over = support <= SUPPORT_MARGIN_M
        else:
            over = False
        if not upright:
            failed.append((ev.settled, f"not upright {SETTLED_AFTER_S:g} s after touchdown (tilt {tilt:.0f} deg)"))
        if support is None:
            failed.append((ev.settled, f"no foot on the ground {SETTLED_AFTER_S:g} s after touchdown"))
        elif not over:
            failed.append((ev.settled, f"COM not above the feet {SETTLED_AFTER_S:g} s after touchdown "
                                       f"({support:.3f} m outside)"))
    elif ev.touchdown is not None:
        failed.append((end, f"the run ended before touchdown + {SETTLED_AFTER_S:g} s"))

    failed.sort(key=lambda item: item[0])          # stable: what was found first at one tick stays first
    warnings.sort(key=lambda item: item[0])
    failures = tuple(msg for _, msg in failed)
    takeoff_end = ev.liftoff if ev.liftoff is not None else n
    window = slice(takeoff_start, takeoff_end)
    ori = np.asarray(orientation_error_deg, dtype=float)[window]
    ori = ori[np.isfinite(ori)]
    times = np.asarray(tick_time_us, dtype=float)
    times = times[np.isfinite(times)]
    sat = np.asarray(saturated_joints) > 0
    sim_time = n * ctrl_dt_s
    return TrackMetrics(
        status=status,
        success=not failures,
        failures=failures,
        failure_reason=failures[0] if failures else None,
        warnings=tuple(msg for _, msg in warnings),
        left_ground=ev.liftoff is not None,
        touched_down=ev.touchdown is not None,
        body_contact=touched_body,
        trunk_contact=trunk_time is not None,
        leg_contact=leg_time is not None,
        trunk_contact_time_s=trunk_time,
        leg_contact_time_s=leg_time,
        upright=upright,
        tilt_deg=tilt,
        com_over_support=over,
        support_distance_m=support,
        obstacle_strikes=tuple(strikes),
        landing_surface_miss_m=miss,
        liftoff_time_s=liftoff_time,
        touchdown_time_s=touchdown_time,
        touchdown_com_m=_vec(td_com),
        target_landing_m=_vec(target),
        landing_error_m=_vec(err),
        landing_error_horizontal_m=err_h,
        jump_distance_m=distance,
        landing_error_pct=pct,
        liftoff_velocity_mps=_vec(liftoff_vel),
        liftoff_velocity_error_mps=_vec(liftoff_vel_err),
        max_orientation_error_deg=float(ori.max()) if ori.size else None,
        torque_saturation_ticks=int(np.count_nonzero(sat[window])),
        torque_saturation_ticks_total=int(np.count_nonzero(sat)),
        qp_failures=int(np.count_nonzero(np.asarray(qp_failed, dtype=bool)[window])),
        tick_time_us_median=float(np.median(times)) if times.size else None,
        tick_time_us_p99=float(np.percentile(times, 99)) if times.size else None,
        sim_time_s=sim_time,
        wall_time_s=float(wall_time_s),
        real_time_factor=sim_time / wall_time_s if wall_time_s > 0 else None,
    )


def _landing_miss(com_xy: np.ndarray, region: dict[str, Any]) -> tuple[float, str]:
    """How far, m, ``com_xy`` (2,) is outside the landing region (0 inside), and a phrase naming where.

    ``region``: :meth:`jumpcli.plan.terrain.SupportPatch.as_dict` (None for an unbounded side).
    """
    worst, where = 0.0, "on the landing surface"
    for axis, name in enumerate("xy"):
        lo, hi = region["lo_m"][axis], region["hi_m"][axis]
        v = float(com_xy[axis])
        short, past = ("short of", "past") if axis == 0 else ("beside", "beside")
        if lo is not None and lo - v > worst:
            worst = lo - v
            where = f"{worst:.2f} m {short} {region['lo_edges'][axis]} ({name} = {lo:.2f} m)"
        if hi is not None and v - hi > worst:
            worst = v - hi
            where = f"{worst:.2f} m {past} {region['hi_edges'][axis]} ({name} = {hi:.2f} m)"
    return worst, where
