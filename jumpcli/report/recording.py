"""Rerun recordings of a plan and its tracking rollouts (``jumpcli report``).

This is the only module of jumpcli that imports :mod:`rerun`. :func:`write_recording` writes
one ``.rrd`` file (atomically) and can also stream the same data to a viewer.

Timelines. A static jump lives on one timeline, :data:`TIMELINE` (``"sim_time"``, seconds since
the start of takeoff, the plan's t = 0; a rollout's stand before takeoff has negative times).
A running jump (a rollout with a ``run`` record, :mod:`jumpcli.run.running`) puts the run-up and the
jump on one time line too, the simulation time: ``sim_time`` is then seconds since the start of
the run's stand (``Rollout.t_s``), the reference drawn from the start of its run's takeoff; a
second timeline, :data:`TAKEOFF_TIMELINE` (``"takeoff_time"``, seconds since the start of each
source's own takeoff), lines the sources up at their takeoffs. Offline arrays are sent as columns
(``send_columns``), one call per entity, never one log call per sample.
Entity layout (``<src>`` is ``reference`` for the plan, else the rollout's controller name with
``-`` written ``_``, e.g. ``vboc``, ``open_loop``):

- ``world/terrain/ground``, ``world/terrain/boxes``: ground slabs (cut at gaps) and the
  terrain's boxes, static.
- ``world/target``: the landing target (the plan's desired touchdown COM), static point.
- ``world/reference/com_path``: the planned COM path over takeoff, static line strip;
  ``world/reference/flight_path``: its predicted ballistic flight to touchdown;
  ``world/reference/touchdown``: the predicted touchdown COM.
- ``world/reference/body``: the planned single rigid body (the trunk box at the planned COM
  pose), ``world/reference/feet`` and ``world/reference/forces/planned`` (planned ground
  forces as arrows at the feet, :data:`FORCE_ARROW_M_PER_N`), per sample.
- ``world/<src>/robot/<body>/<geom>``: the robot as simulated, each geom of the rollout's own scene
  MJCF (``scene_mjcf``: a payload's box included) in its body frame (static), each body posed per
  sample by a ``Transform3D`` column on ``world/<src>/robot/<body>``. Each rollout has its own 3D
  view (the terrain, the target, the reference and that rollout), so robots are not drawn over
  each other.
- ``world/<src>/com_path`` (static), ``world/<src>/com`` (per sample), ``world/<src>/touchdown``.
- ``world/<src>/forces/applied``: the contact forces the simulator measured, at the feet;
  ``world/<src>/forces/commanded``: the forces the controller asked for (zero outside takeoff).
- ``plots/<quantity>/<src>``: scalar time series, one per source on the same plot, the unit in the
  quantity's name (:func:`plot_quantities`): COM position ``com_pos_m/<axis>`` and velocity
  ``com_vel_mps/<axis>``, body angular velocity ``omega_body_radps/<axis>``, the Euler angles in
  the plan's sequence ``euler_deg/<axis>`` (unwrapped), the orientation error on SO(3)
  ``rot_err_deg`` (the rollout's geodesic angle to the plan; rollouts only, takeoff only, where it
  is defined) and the ground force on each foot ``force_n/<foot>/<axis>`` (planned for the
  reference, measured for a rollout).
- rollouts only (:func:`rollout_plot_quantities`): joint angles ``joint_pos_rad/<joint>``,
  velocities ``joint_vel_radps/<joint>`` and applied torques ``torque_nm/<joint>``, and at takeoff
  ticks the controller's ``tick_time_us`` and the QP's ``qp_iterations``. Beside each angle and
  torque, ``plots/<quantity>/<joint>/limits`` draws the model's limits (two lines: the scene's
  ``jnt_range`` and motor torque range, :func:`jumpcli.sim.geometry.joint_limits`; it states no
  velocity limit).
- ``contact/<src>/<foot>``: each foot's contact as a state lane (``down``/``up``; planned for the
  reference, up to its predicted touchdown; measured for a rollout); ``contact/<src>/legs``: a
  rollout's trunk, thigh or shank on the terrain (``touching``/``clear``); ``qp/<src>``: a
  rollout's QP outcome over the takeoff ticks (``solved``; ``failed``: the planned forces used).
- ``phase/<src>``: the phase (:data:`PHASES`: stand, run-up, takeoff, flight, landing, gait; a
  rollout's ``settle`` is shown as ``stand``) as a state (``StateChange``), styled by a static
  ``StateConfiguration``; ``events``: the same transitions, the marks and any notes as a text log.
- ``marks/<src>/<mark>`` (:data:`MARKS`: ``trigger``, a running jump's planning of its takeoff;
  ``takeoff_start``, the plan's t = 0; the measured ``liftoff`` and ``touchdown``): one text-log
  row at the mark's time each (a dot in the time panel); ``world/<src>/marks``: the COM at each
  mark, labelled points (static).
- ``fig6/<quantity>/<series>`` (running jumps that took off; :mod:`jumpcli.report.comparison`): the
  paper's Fig. 6, over :data:`jumpcli.report.comparison.COMPARISON_WINDOW_S` from the start of each
  run's takeoff, for the quantities of :data:`jumpcli.report.comparison.QUANTITIES` (COM x and z, COM
  velocity x and z, pitch in deg, pitch rate in deg/s): ``reference`` (the sec. 2 reference and
  its flight, a line), ``optimization`` (the NLP's knots, points) of the plan the run tracked,
  and one line per rollout (``vboc``, ``open_loop``). On ``takeoff_time`` they start at 0, on
  ``sim_time`` at their run's takeoff. A rollout of another run folder of the same motion (see
  :func:`write_recording`'s ``comparison_rollouts``) appears here only.

For a running jump the reference (``world/reference``, ``plots/*/reference``) is the plan the
run tracked, planned during the run and kept in the rollout (:func:`jumpcli.report.comparison.tracked_plan`;
the plan file holds only the nominal plan, drawn instead, with a note, for an older rollout).

A default blueprint lays this out as one 3D view per rollout (one for a plan alone), the phase,
contact and QP lanes, the events, and tabs of plots (Fig. 6 first for a running jump, its views
showing the window on either timeline).
"""

from __future__ import annotations

import re
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from jumpcli.plan import so3
from jumpcli.atomic import atomic_path
from jumpcli.report.comparison import (FIG6_LAYOUT, KIND_OPTIMIZATION, KIND_REFERENCE, QUANTITIES, QUANTITY_LABELS,
                                TakeoffComparison, is_running, rollout_names, takeoff_comparison, takeoff_start_sim_s,
                                took_off)
from jumpcli.constants import GRAVITY_WORLD_MPS2, N_FEET
from jumpcli.errors import InputError
from jumpcli.plan.euler import euler_from_rotation, unwrap_euler
from jumpcli.plan.planner import Plan
from jumpcli.sim.scene import PAYLOAD_BODY
from jumpcli.sim.geometry import GeomSpec, JointLimits, body_poses, joint_limits, robot_geoms
from jumpcli.plan.terrain import Terrain

if TYPE_CHECKING:
    from jumpcli.run.rollout import Rollout

__all__ = [
    "APPLICATION_ID",
    "FORCE_ARROW_M_PER_N",
    "MARKS",
    "PHASES",
    "REFERENCE_SOURCE",
    "plot_quantities",
    "rollout_plot_quantities",
    "TAKEOFF_TIMELINE",
    "TIMELINE",
    "VIEWER_TIMEOUT_S",
    "source_name",
    "write_recording",
]

APPLICATION_ID: str = "jumpcli"
TIMELINE: str = "sim_time"
TAKEOFF_TIMELINE: str = "takeoff_time"
REFERENCE_SOURCE: str = "reference"
PHASES: tuple[str, ...] = ("stand", "run-up", "takeoff", "flight", "landing", "gait")
MARKS: tuple[str, ...] = ("trigger", "takeoff_start", "liftoff", "touchdown")
# Arrow length per newton of ground force: 100 N is drawn 0.2 m long.
FORCE_ARROW_M_PER_N: float = 0.002
# Ground slabs extend this far beyond every drawn point, m; they are this thick.
GROUND_MARGIN_M: float = 0.6
GROUND_THICKNESS_M: float = 0.01
# Viewer streaming: the port a spawned viewer listens on, and how long to wait for a viewer, s.
VIEWER_PORT: int = 9876
VIEWER_TIMEOUT_S: float = 10.0

_AXES = "xyz"


def plot_quantities(leg_names: Sequence[str]) -> tuple[str, ...]:
    """Names under ``plots/`` of the plan and the rollouts of a robot with these legs (module docstring)."""
    return (
        *(f"com_pos_m/{a}" for a in _AXES),                 # COM position, world, m
        *(f"com_vel_mps/{a}" for a in _AXES),               # COM velocity, world, m/s
        *(f"omega_body_radps/{a}" for a in _AXES),          # angular velocity, body frame, rad/s
        *(f"euler_deg/{a}" for a in _AXES),                 # Euler angles, plan's sequence, deg
        "rot_err_deg",                                      # geodesic angle to the plan, deg
        *(f"force_n/{foot}/{a}" for foot in leg_names for a in _AXES),  # ground force on each foot, world, N
    )


# Joint quantities with the model's limits drawn beside them.
_LIMITED: tuple[str, ...] = ("joint_pos_rad", "torque_nm")


def rollout_plot_quantities(joint_names: Sequence[str]) -> tuple[str, ...]:
    """Names under ``plots/`` of the rollouts only, for a robot with these joints (its MJCF's names)."""
    return (
        *(f"joint_pos_rad/{j}" for j in joint_names),       # joint angle, rad
        *(f"joint_vel_radps/{j}" for j in joint_names),     # joint velocity, rad/s
        *(f"torque_nm/{j}" for j in joint_names),           # applied motor torque, N m
        "tick_time_us",                                     # controller wall time per takeoff tick, us
        "qp_iterations",                                    # the QP's iterations per takeoff tick
    )
LIMITS_SERIES: str = "limits"
CONTACT_STATES: tuple[str, ...] = ("down", "up")
LEG_CONTACT_STATES: tuple[str, ...] = ("touching", "clear")
QP_STATES: tuple[str, ...] = ("solved", "failed", "off")

_REFERENCE_COLOR = (110, 110, 110, 255)
_KNOWN_COLORS = {"vboc": (31, 119, 180, 255), "open_loop": (255, 127, 14, 255)}
_PALETTE = ((44, 160, 44, 255), (214, 39, 40, 255), (148, 103, 189, 255), (140, 86, 75, 255),
            (227, 119, 194, 255), (188, 189, 34, 255), (23, 190, 207, 255))
# stand grey, run-up violet, takeoff green, flight blue, landing red, gait teal.
_PHASE_COLORS = ((150, 150, 150, 255), (148, 103, 189, 255), (44, 160, 44, 255), (31, 119, 180, 255),
                 (214, 39, 40, 255), (23, 190, 207, 255))
_OPTIMIZATION_COLOR = (20, 20, 20, 255)
_STATE_COLORS: dict[str, tuple[int, int, int, int]] = {
    "down": (44, 160, 44, 255), "up": (220, 220, 220, 255), "touching": (214, 39, 40, 255),
    "clear": (220, 220, 220, 255), "solved": (44, 160, 44, 255), "failed": (214, 39, 40, 255),
    "off": (220, 220, 220, 255)}
_LIMIT_COLOR = (214, 39, 40, 255)
_TERRAIN_COLOR = (153, 115, 77, 255)
_GROUND_COLOR = (200, 200, 190, 255)
_TARGET_COLOR = (230, 30, 30, 255)


@dataclass(frozen=True, eq=False)
class _Track:
    """One source's trajectory in a common form: the plan or a rollout, n samples.

    World frame, SI units; ``t_s`` on :data:`TIMELINE`. ``forces_n`` maps an arrow name
    (``planned``, ``applied``, ``commanded``) to (n, 4, 3) forces at ``feet_m``; ``plot_force``
    names the one plotted. ``phase_t_s``/``phase_names`` are the phase transitions. A rollout
    also has ``qpos`` (n, nq) and ``rot_err_deg`` (n,), NaN where it has no plan to follow.
    ``takeoff_offset_s``: in a running jump's recording, the ``t_s`` of this source's takeoff
    start (its :data:`TAKEOFF_TIMELINE` is ``t_s`` minus it); None: one timeline only.
    ``marks``: :class:`_Mark` s on ``t_s``'s clock. ``contact_t_s`` (k,) and ``contact`` (k, 4): the
    feet's contact (planned or measured) for the lanes. A rollout also has ``leg_contact`` (n,), the
    joint angles, velocities and applied torques (n, 12), ``tick_time_us``, ``qp_iterations`` and
    ``qp_failed`` (n,), and ``limits``, its scene's :class:`jumpcli.sim.geometry.JointLimits`.
    ``leg_names`` (4,) and ``joint_names`` (12,): its robot's (plot and lane names).
    """

    source: str
    t_s: np.ndarray
    com_pos_m: np.ndarray
    com_vel_mps: np.ndarray
    R: np.ndarray
    omega_body_radps: np.ndarray
    feet_m: np.ndarray
    forces_n: dict[str, np.ndarray]
    plot_force: str
    phase_t_s: np.ndarray
    phase_names: tuple[str, ...]
    touchdown_com_m: np.ndarray | None = None
    qpos: np.ndarray | None = None
    rot_err_deg: np.ndarray | None = None
    extra_paths: dict[str, np.ndarray] = field(default_factory=dict)
    takeoff_offset_s: float | None = None
    marks: tuple[_Mark, ...] = ()
    contact_t_s: np.ndarray | None = None
    contact: np.ndarray | None = None
    leg_contact: np.ndarray | None = None
    joint_pos_rad: np.ndarray | None = None
    joint_vel_radps: np.ndarray | None = None
    torque_nm: np.ndarray | None = None
    tick_time_us: np.ndarray | None = None
    qp_iterations: np.ndarray | None = None
    qp_failed: np.ndarray | None = None
    limits: JointLimits | None = None
    leg_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    replans: tuple["_Replan", ...] = ()


@dataclass(frozen=True)
class _Replan:
    """A replan of a rollout (``vboc-replan``) that gave a plan: at ``t_s`` (its track's clock), its planned
    COM at the knots (k, 3) and predicted touchdown COM (3,), world, m, and its status."""

    t_s: float
    com_path_m: np.ndarray
    landing_m: np.ndarray
    status: str


@dataclass(frozen=True)
class _Mark:
    """A moment of a rollout: ``name`` (of :data:`MARKS`) at ``t_s`` (its track's clock), the
    text logged, and the COM then, world, m (None if unknown)."""

    name: str
    t_s: float
    text: str
    com_m: np.ndarray | None


def source_name(controller: str) -> str:
    """The entity-path name of a controller: lower case, runs of other characters as ``_``."""
    name = re.sub(r"[^0-9a-zA-Z]+", "_", controller.strip()).strip("_").lower()
    if not name:
        raise InputError(f"controller name {controller!r} has no letters or digits")
    return name


# --------------------------------------------------------------------------- sources


def _plan_track(plan: Plan, start_s: float = 0.0, running: bool = False) -> _Track:
    """The plan's takeoff at the control rate, with its predicted flight as an extra path.

    ``start_s``: the ``sim_time`` of the plan's t = 0 (a running jump's takeoff start, s);
    ``running``: also on :data:`TAKEOFF_TIMELINE`.
    """
    tr, pred = plan.tracking, plan.prediction
    t_flight = np.arange(0.0, float(pred.flight_time_s), tr.ctrl_dt_s)
    t_flight = np.append(t_flight, float(pred.flight_time_s))
    flight = (pred.liftoff_com_pos_m + np.outer(t_flight, pred.liftoff_com_vel_mps)
              + 0.5 * np.outer(t_flight**2, GRAVITY_WORLD_MPS2))
    # Planned stance over the takeoff, every foot up at the planned liftoff and down at the predicted touchdown.
    t_plan = np.asarray(tr.t_s, dtype=float)
    before = t_plan < float(pred.liftoff_time_s) - 1e-9
    n_feet = N_FEET
    contact_t = np.concatenate([t_plan[before], [float(pred.liftoff_time_s), float(pred.touchdown_time_s)]]) + start_s
    contact = np.vstack([np.asarray(tr.contact, dtype=bool)[before], np.zeros((1, n_feet), bool),
                         np.ones((1, n_feet), bool)])
    return _Track(
        source=REFERENCE_SOURCE,
        t_s=np.asarray(tr.t_s, dtype=float) + start_s,
        com_pos_m=np.asarray(tr.com_pos_m, dtype=float),
        com_vel_mps=np.asarray(tr.com_vel_mps, dtype=float),
        R=np.asarray(tr.R, dtype=float),
        omega_body_radps=np.asarray(tr.omega_body_radps, dtype=float),
        feet_m=np.asarray(tr.feet_m, dtype=float),
        forces_n={"planned": np.asarray(tr.forces_n, dtype=float)},
        plot_force="planned",
        phase_t_s=np.array([float(tr.t_s[0]), float(pred.liftoff_time_s), float(pred.touchdown_time_s)]) + start_s,
        phase_names=("takeoff", "flight", "landing"),
        touchdown_com_m=np.asarray(pred.touchdown_com_pos_m, dtype=float),
        extra_paths={"flight_path": flight},
        takeoff_offset_s=start_s if running else None,
        contact_t_s=contact_t,
        contact=contact,
        leg_names=plan.spec.robot.leg_names,
        joint_names=plan.spec.robot.joint_names,
    )


# Rollout phase codes (jumpcli.run.rollout.PHASES) as the names drawn: its "settle" is the stand.
_ROLLOUT_PHASE_NAMES: dict[str, str] = {"settle": "stand"}


def _rollout_track(rollout: Rollout, source: str, running: bool = False) -> _Track:
    """A rollout, its phase changes, marks and touchdown: on the plan's clock (``t_takeoff_s``), or
    with ``running`` on the simulation time (``t_s``) with its takeoff start as the offset."""
    from jumpcli.run.rollout import PHASES as ROLLOUT_PHASES

    t = np.asarray(rollout.t_s if running else rollout.t_takeoff_s, dtype=float)
    offset = takeoff_start_sim_s(rollout) if running else None
    if len(t) == 0:
        raise InputError(f"{rollout.controller} rollout of {rollout.motion}: no ticks to draw")
    phase = np.asarray(rollout.phase)
    change = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
    names = []
    for code in phase[change]:
        name = ROLLOUT_PHASES.get(int(code))
        if name is None:
            raise InputError(f"{rollout.controller} rollout of {rollout.motion}: unknown phase code {int(code)}")
        names.append(_ROLLOUT_PHASE_NAMES.get(name, name))
    td = rollout.metrics.touchdown_com_m
    robot = rollout.robot_description
    limits = joint_limits(rollout.scene_mjcf, robot=robot)
    qpos, qvel = np.asarray(rollout.qpos, dtype=float), np.asarray(rollout.qvel, dtype=float)
    return _Track(
        source=source,
        t_s=t,
        com_pos_m=np.asarray(rollout.com_pos_m, dtype=float),
        com_vel_mps=np.asarray(rollout.com_vel_mps, dtype=float),
        R=np.asarray(rollout.R_world_body, dtype=float),
        omega_body_radps=np.asarray(rollout.omega_body_radps, dtype=float),
        feet_m=np.asarray(rollout.feet_m, dtype=float),
        forces_n={"applied": np.asarray(rollout.forces_measured_n, dtype=float),
                  "commanded": np.asarray(rollout.forces_cmd_n, dtype=float)},
        plot_force="applied",
        phase_t_s=t[change],
        phase_names=tuple(names),
        touchdown_com_m=None if td is None else np.asarray(td, dtype=float),
        qpos=qpos,
        rot_err_deg=np.asarray(rollout.orientation_error_deg, dtype=float),
        takeoff_offset_s=offset,
        marks=_rollout_marks(rollout, source, 0.0 if offset is None else offset),
        contact_t_s=t,
        contact=np.asarray(rollout.foot_contact, dtype=bool),
        leg_contact=np.asarray(rollout.body_contact, dtype=bool),
        joint_pos_rad=qpos[:, limits.qpos_adr],
        joint_vel_radps=qvel[:, limits.dof_adr],
        torque_nm=np.asarray(rollout.tau_applied_nm, dtype=float),
        tick_time_us=np.asarray(rollout.tick_time_us, dtype=float),
        qp_iterations=np.asarray(rollout.qp_iterations, dtype=float),
        qp_failed=np.asarray(rollout.qp_failed, dtype=bool),
        limits=limits,
        leg_names=robot.leg_names,
        joint_names=robot.joint_names,
        replans=tuple(_Replan(t_s=float(r["t_s"]) + (0.0 if offset is None else offset),
                              com_path_m=np.asarray(r["com_path_m"], dtype=float),
                              landing_m=np.asarray(r["landing_m"], dtype=float), status=str(r["status"]))
                      for r in rollout.replans or () if r.get("com_path_m") is not None),
    )


def _rollout_marks(rollout: Rollout, source: str, takeoff_s: float) -> tuple[_Mark, ...]:
    """The trigger (running jumps), the takeoff start, the measured liftoff and touchdown.

    ``takeoff_s`` is the takeoff start on the track's clock (0 on the plan's). The trigger and the
    takeoff start come from the ``run`` record and the takeoff tick, liftoff and touchdown from the
    rollout's metrics (times since the start of takeoff).
    """
    m = rollout.metrics
    com = np.asarray(rollout.com_pos_m, dtype=float)
    n, dt = len(com), float(rollout.ctrl_dt_s)

    def com_at(t_from_takeoff_s: float) -> np.ndarray | None:
        i = int(round(rollout.takeoff_start + t_from_takeoff_s / dt))
        return com[i].copy() if 0 <= i < n else None

    marks: list[_Mark] = []
    run = rollout.run or {}
    if run.get("trigger_time_s") is not None:
        t_trig = float(run["trigger_time_s"]) - (takeoff_start_sim_s(rollout) - takeoff_s)
        dist = run.get("trigger_distance_m")
        planning = run.get("planning_ms")
        text = (f"{source}: trigger: plans the takeoff cycle at t = {float(run['takeoff_start_time_s']):.3f} s "
                f"from the predicted state" + (f", {float(dist):.3f} m before the obstacle" if dist is not None else "")
                + (f"; planning charged {float(planning):.0f} ms" if planning is not None else "")
                + f"; jump {run.get('jump')}")
        trig_com = run.get("trigger_com_m")
        marks.append(_Mark("trigger", t_trig, text, None if trig_com is None else np.asarray(trig_com, dtype=float)))
    if 0 <= rollout.takeoff_start < n:
        marks.append(_Mark("takeoff_start", takeoff_s, f"{source}: takeoff start (the plan's t = 0)", com_at(0.0)))
    if m.liftoff_time_s is not None:
        marks.append(_Mark("liftoff", takeoff_s + float(m.liftoff_time_s),
                           f"{source}: liftoff {float(m.liftoff_time_s):.3f} s after the takeoff start",
                           com_at(float(m.liftoff_time_s))))
    if m.touchdown_time_s is not None:
        td = m.touchdown_com_m
        marks.append(_Mark("touchdown", takeoff_s + float(m.touchdown_time_s),
                           f"{source}: touchdown {float(m.touchdown_time_s):.3f} s after the takeoff start",
                           None if td is None else np.asarray(td, dtype=float)))
    return tuple(marks)


# --------------------------------------------------------------------------- logging helpers


def _color(source: str, index: int) -> tuple[int, int, int, int]:
    if source == REFERENCE_SOURCE:
        return _REFERENCE_COLOR
    return _KNOWN_COLORS.get(source, _PALETTE[index % len(_PALETTE)])


def _xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo's (w, x, y, z) quaternions as Rerun's (x, y, z, w)."""
    q = np.asarray(quat_wxyz, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def _quat_xyzw_from_R(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations as (n, 4) unit quaternions (x, y, z, w), via the rotation vector."""
    phi = so3.log(R)
    theta = np.linalg.norm(phi, axis=-1)
    safe = np.where(theta > 0.0, theta, 1.0)
    axis = np.where((theta > 0.0)[..., None], phi / safe[..., None], np.array([0.0, 0.0, 1.0]))
    return np.concatenate([axis * np.sin(0.5 * theta)[..., None], np.cos(0.5 * theta)[..., None]], axis=-1)


def _time(t_s: np.ndarray, takeoff_offset_s: float | np.ndarray | None = None) -> list[rr.TimeColumn]:
    """Index columns of samples at ``t_s`` on :data:`TIMELINE`, s; with an offset also on
    :data:`TAKEOFF_TIMELINE` at ``t_s - takeoff_offset_s`` (one offset, or one per sample)."""
    t = np.asarray(t_s, dtype=float)
    cols = [rr.TimeColumn(TIMELINE, duration=t)]
    if takeoff_offset_s is not None:
        cols.append(rr.TimeColumn(TAKEOFF_TIMELINE, duration=t - np.asarray(takeoff_offset_s, dtype=float)))
    return cols


def _rotate(quat_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, xyz = quat_wxyz[0], np.asarray(quat_wxyz[1:])
    return v + 2.0 * np.cross(xyz, np.cross(xyz, v) + w * v)


def _log_geom(rec: rr.RecordingStream, path: str, g: GeomSpec, color: tuple[int, ...],
              fill: rr.components.FillMode = rr.components.FillMode.Solid) -> None:
    """One MJCF geom as a static Rerun primitive, placed at its pose in the body frame."""
    pos, quat = np.asarray(g.pos_m), np.asarray(g.quat_wxyz)
    q = _xyzw(quat)
    if g.kind == "box":
        shape = rr.Boxes3D(half_sizes=[g.size], centers=[pos], quaternions=[q], colors=[color], fill_mode=fill)
    elif g.kind in ("sphere", "ellipsoid"):
        half = [g.size[0]] * 3 if g.kind == "sphere" else list(g.size)
        shape = rr.Ellipsoids3D(half_sizes=[half], centers=[pos], quaternions=[q], colors=[color], fill_mode=fill)
    elif g.kind == "capsule":
        # MuJoCo: centred, half-length size[1] along local z. Rerun: from the origin to +z * length.
        start = pos + _rotate(quat, np.array([0.0, 0.0, -g.size[1]]))
        shape = rr.Capsules3D(lengths=[2.0 * g.size[1]], radii=[g.size[0]], translations=[start],
                              quaternions=[q], colors=[color], fill_mode=fill)
    elif g.kind == "cylinder":
        shape = rr.Cylinders3D(lengths=[2.0 * g.size[1]], radii=[g.size[0]], centers=[pos],
                               quaternions=[q], colors=[color], fill_mode=fill)
    elif g.kind == "mesh" and g.mesh_vertices_m is not None and g.mesh_faces is not None:
        # MuJoCo's compiled vertices are in the geom's frame (the mesh re-centred on its centre and principal
        # axes, the geom's compiled pose moved to match): place them in the body frame by that pose.
        verts = pos + _rotate(quat, np.asarray(g.mesh_vertices_m, dtype=float))
        shape = rr.Mesh3D(vertex_positions=verts, triangle_indices=np.asarray(g.mesh_faces, dtype=np.uint32),
                          albedo_factor=color)
    else:
        raise InputError(f"geom {g.name!r}: cannot draw a {g.kind}")
    rec.log(path, shape, static=True)


def _log_arrows(rec: rr.RecordingStream, path: str, t_s: np.ndarray, feet_m: np.ndarray,
                forces_n: np.ndarray, color: tuple[int, ...], offset: float | None = None) -> None:
    """Ground forces as arrows at the feet, one batch of 4 per sample."""
    n = len(t_s)
    rec.log(path, rr.Arrows3D.from_fields(colors=[color], radii=[0.006]), static=True)
    cols = rr.Arrows3D.columns(origins=feet_m.reshape(-1, 3), vectors=(forces_n * FORCE_ARROW_M_PER_N).reshape(-1, 3))
    rec.send_columns(path, indexes=_time(t_s, offset), columns=cols.partition(np.full(n, N_FEET)))


def _scalars(rec: rr.RecordingStream, path: str, t_s: np.ndarray, values: np.ndarray,
             offset: float | None = None) -> None:
    rec.send_columns(path, indexes=_time(t_s, offset),
                     columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _plot_values(track: _Track, euler_seq: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every plotted quantity of a track as (times (k,), values (k,)), keyed by the names of
    :func:`plot_quantities` (and, for a rollout, :func:`rollout_plot_quantities`) of its robot.

    Euler angles are in the plan's sequence ``euler_seq``, unwrapped, in degrees. The
    orientation error is the rollout's own (the controller's geodesic error about the plan),
    sent only where it is defined; the tick time and the QP's iterations only at the ticks the
    takeoff controller ran (the iterations only if it runs a QP).
    """
    t = track.t_s
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for i, a in enumerate(_AXES):
        out[f"com_pos_m/{a}"] = (t, track.com_pos_m[:, i])
        out[f"com_vel_mps/{a}"] = (t, track.com_vel_mps[:, i])
        out[f"omega_body_radps/{a}"] = (t, track.omega_body_radps[:, i])
    euler = np.degrees(unwrap_euler(np.array([euler_from_rotation(R, euler_seq) for R in track.R])))
    for j, a in enumerate(euler_seq):
        out[f"euler_deg/{a}"] = (t, euler[:, j])
    if track.rot_err_deg is not None:
        ok = np.isfinite(track.rot_err_deg)
        if ok.any():
            out["rot_err_deg"] = (t[ok], track.rot_err_deg[ok])
    force = track.forces_n[track.plot_force]
    for k, foot in enumerate(track.leg_names):
        for i, a in enumerate(_AXES):
            out[f"force_n/{foot}/{a}"] = (t, force[:, k, i])
    if track.joint_pos_rad is not None:
        for j, name in enumerate(track.joint_names):
            out[f"joint_pos_rad/{name}"] = (t, track.joint_pos_rad[:, j])
            out[f"joint_vel_radps/{name}"] = (t, track.joint_vel_radps[:, j])
            out[f"torque_nm/{name}"] = (t, track.torque_nm[:, j])
    if track.tick_time_us is not None:
        ticked = np.isfinite(track.tick_time_us)
        if ticked.any():
            out["tick_time_us"] = (t[ticked], track.tick_time_us[ticked])
            if np.any(track.qp_iterations[ticked] > 0) or np.any(track.qp_failed[ticked]):
                out["qp_iterations"] = (t[ticked], track.qp_iterations[ticked])
    return out


def _changes(values: np.ndarray) -> np.ndarray:
    """Indices where a (k,) sequence takes a new value (the first sample included)."""
    v = np.asarray(values)
    return np.flatnonzero(np.r_[True, v[1:] != v[:-1]]) if len(v) else np.zeros(0, dtype=int)


def _lanes(track: _Track) -> dict[str, tuple[np.ndarray, list[str], tuple[str, ...]]]:
    """The track's state lanes: entity path -> (times of the changes, the states then, the states' names).

    Each foot's contact, a rollout's leg contact, and its QP outcome over the takeoff ticks (then ``off``).
    """
    src = track.source
    lanes: dict[str, tuple[np.ndarray, list[str], tuple[str, ...]]] = {}
    if track.contact is not None and track.contact_t_s is not None:
        for k, foot in enumerate(track.leg_names):
            idx = _changes(track.contact[:, k])
            lanes[f"contact/{src}/{foot}"] = (track.contact_t_s[idx],
                                              [CONTACT_STATES[0] if c else CONTACT_STATES[1]
                                               for c in track.contact[idx, k]], CONTACT_STATES)
    if track.leg_contact is not None:
        idx = _changes(track.leg_contact)
        lanes[f"contact/{src}/legs"] = (track.t_s[idx], [LEG_CONTACT_STATES[0] if c else LEG_CONTACT_STATES[1]
                                                          for c in track.leg_contact[idx]], LEG_CONTACT_STATES)
    if track.tick_time_us is not None:
        ticked = np.isfinite(track.tick_time_us)
        qp = ticked & ((track.qp_iterations > 0) | track.qp_failed)
        if qp.any():
            state = np.where(~qp, 2, np.where(track.qp_failed, 1, 0))
            first = int(np.flatnonzero(qp)[0])
            idx = first + _changes(state[first:])
            lanes[f"qp/{src}"] = (track.t_s[idx], [QP_STATES[int(c)] for c in state[idx]], QP_STATES)
    return lanes


# --------------------------------------------------------------------------- content


def _log_terrain(rec: rr.RecordingStream, terrain: Terrain, points_m: np.ndarray) -> None:
    lo = points_m[:, :2].min(axis=0) - GROUND_MARGIN_M
    hi = points_m[:, :2].max(axis=0) + GROUND_MARGIN_M
    # Ground: the strip [lo_x, hi_x] minus the gaps, as thin slabs with their tops at z = 0.
    cuts = sorted((g.x_min_m, g.x_max_m) for g in terrain.gaps)
    pieces, x = [], float(lo[0])
    for g_lo, g_hi in cuts:
        if g_lo > x:
            pieces.append((x, min(g_lo, float(hi[0]))))
        x = max(x, g_hi)
    if x < hi[0]:
        pieces.append((x, float(hi[0])))
    pieces = [(a, b) for a, b in pieces if b > a]
    if pieces:
        mins = [[a, lo[1], -GROUND_THICKNESS_M] for a, _ in pieces]
        sizes = [[b - a, hi[1] - lo[1], GROUND_THICKNESS_M] for a, b in pieces]
        rec.log("world/terrain/ground", rr.Boxes3D(mins=mins, sizes=sizes, colors=[_GROUND_COLOR],
                                                   fill_mode=rr.components.FillMode.Solid), static=True)
    if terrain.boxes:
        rec.log("world/terrain/boxes", rr.Boxes3D(
            mins=[b.min_m for b in terrain.boxes],
            sizes=[np.subtract(b.max_m, b.min_m) for b in terrain.boxes],
            labels=[b.name for b in terrain.boxes], colors=[_TERRAIN_COLOR],
            fill_mode=rr.components.FillMode.Solid), static=True)


def _log_track(rec: rr.RecordingStream, track: _Track, color: tuple[int, ...],
               plots: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """What every source has: paths, COM marker, forces, touchdown, plots, phases and marks."""
    src, t, off = track.source, track.t_s, track.takeoff_offset_s
    root = f"world/{src}"
    rec.log(f"{root}/com_path", rr.LineStrips3D([track.com_pos_m], colors=[color], radii=[0.004],
                                                labels=[f"{src} COM"]), static=True)
    for name, path in track.extra_paths.items():
        faded = (*color[:3], 140)
        rec.log(f"{root}/{name}", rr.LineStrips3D([path], colors=[faded], radii=[0.003]), static=True)
    rec.log(f"{root}/com", rr.Points3D.from_fields(colors=[color], radii=[0.015]), static=True)
    rec.send_columns(f"{root}/com", indexes=_time(t, off), columns=rr.Points3D.columns(positions=track.com_pos_m))
    for name, forces in track.forces_n.items():
        _log_arrows(rec, f"{root}/forces/{name}", t, track.feet_m, forces, color, off)
    if track.touchdown_com_m is not None:
        rec.log(f"{root}/touchdown", rr.Points3D([track.touchdown_com_m], colors=[color], radii=[0.02],
                                                 labels=[f"{src} touchdown"]), static=True)
    for quantity, (times, values) in plots.items():
        path = f"plots/{quantity}/{src}"
        rec.log(path, rr.SeriesLines(colors=[color], names=[src], widths=[2.0 if src == REFERENCE_SOURCE else 1.5]),
                static=True)
        _scalars(rec, path, times, values, off)
    rec.log(f"phase/{src}", rr.StateConfiguration(values=list(PHASES), colors=list(_PHASE_COLORS)), static=True)
    rec.send_columns(f"phase/{src}", indexes=_time(track.phase_t_s, off),
                     columns=rr.StateChange.columns(state=list(track.phase_names)))
    for path, (times, states, names) in _lanes(track).items():
        rec.log(path, rr.StateConfiguration(values=list(names), colors=[_STATE_COLORS[n] for n in names]),
                static=True)
        rec.send_columns(path, indexes=_time(times, off), columns=rr.StateChange.columns(state=states))
    for mark in track.marks:
        rec.send_columns(f"marks/{src}/{mark.name}", indexes=_time([mark.t_s], off),
                         columns=rr.TextLog.columns(text=[mark.text], level=["INFO"]))
    _log_replans(rec, track, color)
    placed = [mk for mk in track.marks if mk.com_m is not None]
    if placed:
        rec.log(f"{root}/marks", rr.Points3D([mk.com_m for mk in placed], labels=[mk.name for mk in placed],
                                             colors=[color], radii=[0.012]), static=True)


def _log_replans(rec: rr.RecordingStream, track: _Track, color: tuple[int, ...]) -> None:
    """A replanning rollout's successive plans: each accepted one's COM path (its knots, on to its predicted
    touchdown) at the replan's time under ``replan/path`` (scrubbing shows the plan of the moment), and all of
    them faded, with their predicted touchdowns, under ``replan/paths`` and ``replan/touchdowns``."""
    accepted = [r for r in track.replans if r.status == "accepted"]
    if not accepted:
        return
    root = f"world/{track.source}/replan"
    strips = [np.vstack([r.com_path_m, r.landing_m]) for r in accepted]
    faded = (*color[:3], 70)
    rec.log(f"{root}/paths", rr.LineStrips3D(strips, colors=[faded], radii=[0.002]), static=True)
    rec.log(f"{root}/touchdowns", rr.Points3D([r.landing_m for r in accepted], colors=[faded], radii=[0.008]),
            static=True)
    for r, strip in zip(accepted, strips):
        rec.set_time(TIMELINE, duration=r.t_s)
        if track.takeoff_offset_s is not None:
            rec.set_time(TAKEOFF_TIMELINE, duration=r.t_s - track.takeoff_offset_s)
        rec.log(f"{root}/path", rr.LineStrips3D([strip], colors=[color], radii=[0.005],
                                                labels=[f"{track.source} plan at {r.t_s:.3f} s"]))
    rec.reset_time()


def _log_events(rec: rr.RecordingStream, tracks: Sequence[_Track], notes: Sequence[str] = ()) -> None:
    """Every source's phase changes and marks, then the notes (at t = 0, as warnings), as one text log."""
    rows: list[tuple[float, float | None, str, str]] = []
    for tr in tracks:
        rows += [(float(t), tr.takeoff_offset_s, f"{tr.source}: {name}", "INFO")
                 for t, name in zip(tr.phase_t_s, tr.phase_names)]
        rows += [(mk.t_s, tr.takeoff_offset_s, mk.text, "INFO") for mk in tr.marks]
    two = any(tr.takeoff_offset_s is not None for tr in tracks)
    rows += [(0.0, 0.0 if two else None, note, "WARN") for note in notes]
    rows.sort(key=lambda r: r[0])
    t = np.array([r[0] for r in rows])
    offsets = np.array([0.0 if r[1] is None else r[1] for r in rows]) if two else None
    rec.send_columns("events", indexes=_time(t, offsets),
                     columns=rr.TextLog.columns(text=[r[2] for r in rows], level=[r[3] for r in rows]))


def _log_reference_body(rec: rr.RecordingStream, track: _Track, geoms: Sequence[GeomSpec]) -> None:
    """The planner's single rigid body: the trunk box at the planned COM pose, and the feet."""
    root = f"world/{REFERENCE_SOURCE}"
    trunk = [g for g in geoms if g.body == geoms[0].body and g.kind == "box"][:1]    # the root body's box
    if trunk:
        rec.log(f"{root}/body/trunk", rr.Boxes3D(half_sizes=[trunk[0].size], colors=[(*_REFERENCE_COLOR[:3], 90)],
                                                 fill_mode=rr.components.FillMode.TransparentFillMajorWireframe),
                static=True)
    rec.send_columns(f"{root}/body", indexes=_time(track.t_s, track.takeoff_offset_s),
                     columns=rr.Transform3D.columns(translation=track.com_pos_m,
                                                    quaternion=_quat_xyzw_from_R(track.R)))
    n = len(track.t_s)
    rec.log(f"{root}/feet", rr.Points3D.from_fields(colors=[_REFERENCE_COLOR], radii=[0.012]), static=True)
    rec.send_columns(f"{root}/feet", indexes=_time(track.t_s, track.takeoff_offset_s),
                     columns=rr.Points3D.columns(positions=track.feet_m.reshape(-1, 3)).partition(np.full(n, N_FEET)))


@dataclass(frozen=True, eq=False)
class _Robot:
    """A rollout's robot as drawn: the geoms of its own scene, its bodies and their poses (n, bodies, 7)."""

    geoms: tuple[GeomSpec, ...]
    bodies: tuple[str, ...]
    poses: np.ndarray


def _robot(track: _Track, scene_xml: str) -> _Robot:
    geoms = robot_geoms(scene_xml)
    bodies = tuple(dict.fromkeys(g.body for g in geoms))
    return _Robot(geoms=geoms, bodies=bodies, poses=body_poses(track.qpos, bodies, scene_xml))



def _log_robot(rec: rr.RecordingStream, source: str, t_s: np.ndarray, robot: _Robot, color: tuple[int, ...],
               offset: float | None = None) -> None:
    """The MJCF robot of one rollout: static geoms under per-sample body transforms.

    The trunk carries the source's colour; with a payload welded inside it, the trunk is drawn
    see-through so that the payload shows.
    """
    root = f"world/{source}/robot"
    trunk = robot.bodies[0]
    see_through = PAYLOAD_BODY in robot.bodies
    for g in robot.geoms:
        tint = color if g.body == trunk else tuple(int(round(255 * c)) for c in g.rgba)
        fill = (rr.components.FillMode.TransparentFillMajorWireframe if see_through and g.body == trunk
                else rr.components.FillMode.Solid)
        _log_geom(rec, f"{root}/{g.body}/{g.name}", g, tint, fill)
    for i, body in enumerate(robot.bodies):
        rec.send_columns(f"{root}/{body}", indexes=_time(t_s, offset),
                         columns=rr.Transform3D.columns(translation=robot.poses[:, i, :3],
                                                        quaternion=_xyzw(robot.poses[:, i, 3:])))


def _log_limits(rec: rr.RecordingStream, limits: JointLimits, tracks: Sequence[_Track],
                joint_names: Sequence[str]) -> None:
    """The model's joint-angle and torque limits beside each joint's plot: two lines over every track's span."""
    lo = min(float(tr.t_s[0]) for tr in tracks)
    hi = max(float(tr.t_s[-1]) for tr in tracks)
    # On the takeoff timeline too (a running jump): from the earliest to the latest any source reaches.
    offsets = [tr.takeoff_offset_s for tr in tracks if tr.takeoff_offset_s is not None]
    offset = None if not offsets else np.array([max(offsets), min(offsets)])
    for quantity, table in (("joint_pos_rad", limits.angle_rad), ("torque_nm", limits.torque_nm)):
        for j, name in enumerate(joint_names):
            path = f"plots/{quantity}/{name}/{LIMITS_SERIES}"
            rec.log(path, rr.SeriesLines(colors=[_LIMIT_COLOR] * 2, names=["min", "max"], widths=[1.0, 1.0]),
                    static=True)
            rec.send_columns(path, indexes=_time(np.array([lo, hi]), offset),
                             columns=rr.Scalars.columns(scalars=np.tile(table[j], (2, 1))))


def _blueprint(euler_seq: str, comparison: TakeoffComparison | None = None,
               rollout_sources: Sequence[str] = (), leg_names: Sequence[str] = (),
               joint_names: Sequence[str] = ()) -> rrb.Blueprint:
    """The default layout: the 3D views, the phase, contact and QP lanes and the events on the left,
    tabs of plots on the right.

    One 3D view per rollout (``rollout_sources``), each showing everything under ``world`` but the
    other rollouts (one view with everything for a plan alone). With a takeoff comparison (a
    running jump) its tab comes first: six plots, each showing only the comparison's window on
    either timeline, and the time panel opens on :data:`TIMELINE`.
    """
    def plots(names: Sequence[str]) -> list[rrb.TimeSeriesView]:
        return [rrb.TimeSeriesView(origin=f"plots/{q}", name=q) for q in names]

    def joints(quantity: str, name: str) -> rrb.Grid:
        return rrb.Grid(*plots([f"{quantity}/{j}" for j in joint_names]), name=name, grid_columns=3)

    tabs = [
        rrb.Grid(*plots([f"com_pos_m/{a}" for a in _AXES]), name="position", grid_columns=1),
        rrb.Grid(*plots([f"com_vel_mps/{a}" for a in _AXES]), name="velocity", grid_columns=1),
        rrb.Grid(*plots([f"omega_body_radps/{a}" for a in _AXES]), name="angular velocity", grid_columns=1),
        rrb.Grid(*plots([f"euler_deg/{a}" for a in euler_seq] + ["rot_err_deg"]), name="orientation",
                 grid_columns=1),
        rrb.Grid(*plots([f"force_n/{foot}/z" for foot in leg_names]), name="foot forces z", grid_columns=2),
        rrb.Grid(*plots([f"force_n/{foot}/{a}" for foot in leg_names for a in "xy"]), name="foot forces xy",
                 grid_columns=2),
    ]
    if rollout_sources:
        tabs += [joints("joint_pos_rad", "joint angles"), joints("joint_vel_radps", "joint velocities"),
                 joints("torque_nm", "joint torques"),
                 rrb.Grid(*plots(["tick_time_us", "qp_iterations"]), name="controller", grid_columns=1)]
    parts: list[rrb.BlueprintPart] = []
    if comparison is not None:
        starts = [s.takeoff_start_sim_s for s in comparison.series]
        w = comparison.window_s
        ranges = [rrb.VisibleTimeRange(TAKEOFF_TIMELINE, start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                       end=rrb.TimeRangeBoundary.absolute(seconds=w)),
                  rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.absolute(seconds=min(starts)),
                                       end=rrb.TimeRangeBoundary.absolute(seconds=max(starts) + w))]
        views = [rrb.TimeSeriesView(origin=f"fig6/{q}", name=QUANTITY_LABELS[q], time_ranges=ranges)
                 for row in FIG6_LAYOUT for q in row]
        tabs.insert(0, rrb.Grid(*views, name="Fig. 6 takeoff", grid_columns=len(FIG6_LAYOUT[0])))
        parts.append(rrb.TimePanel(timeline=TIMELINE))
    if rollout_sources:
        spaces = [rrb.Spatial3DView(origin="world", name=f"3D {src}",
                                    contents=["+ $origin/**", *(f"- /world/{other}/**" for other in rollout_sources
                                                                if other != src)])
                  for src in rollout_sources]
    else:
        spaces = [rrb.Spatial3DView(origin="world", name="3D")]
    left = rrb.Vertical(
        rrb.Horizontal(*spaces) if len(spaces) > 1 else spaces[0],
        rrb.StateTimelineView(origin="phase", name="phase"),
        rrb.StateTimelineView(origin="contact", name="foot contact"),
        rrb.StateTimelineView(origin="qp", name="QP"),
        rrb.TextLogView(origin="events", name="events"),
        row_shares=[6, 1.2, 2, 0.8, 1],
    )
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Tabs(*tabs), column_shares=[3, 2]), *parts,
                         collapse_panels=False)


def _log_comparison(rec: rr.RecordingStream, comparison: TakeoffComparison,
                    colors: dict[str, tuple[int, ...]]) -> None:
    """The Fig. 6 series under ``fig6/<quantity>/<series>``, on both timelines (module docstring)."""
    for s in comparison.series:
        if s.kind == KIND_REFERENCE:
            style: object = rr.SeriesLines(colors=[_REFERENCE_COLOR], names=[s.label], widths=[2.0])
        elif s.kind == KIND_OPTIMIZATION:
            style = rr.SeriesPoints(colors=[_OPTIMIZATION_COLOR], names=[s.label], markers=["circle"],
                                    marker_sizes=[3.0])
        else:
            style = rr.SeriesLines(colors=[colors[s.source]], names=[s.label], widths=[1.5])
        t_sim = s.takeoff_start_sim_s + s.t_s
        for q in QUANTITIES:
            path = f"fig6/{q}/{s.source}"
            rec.log(path, style, static=True)
            _scalars(rec, path, t_sim, s.values[q], s.takeoff_start_sim_s)


@dataclass(frozen=True, eq=False)
class _Content:
    """Everything a recording shows, computed before any of it is sent (errors come first).

    ``tracks[0]`` is the plan (a running jump's: the plan its run tracked); ``trunk`` the nominal
    robot's geoms (the reference's body is its trunk box); ``robots[source]`` a rollout's robot from
    its own scene; ``comparison`` the Fig. 6 data (running jumps that took off, else None);
    ``notes`` what could not be drawn and why.
    """

    plan: Plan
    tracks: tuple[_Track, ...]
    trunk: tuple[GeomSpec, ...]
    robots: dict[str, _Robot]
    plots: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]
    comparison: TakeoffComparison | None = None
    colors: dict[str, tuple[int, ...]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def rollout_sources(self) -> tuple[str, ...]:
        return tuple(tr.source for tr in self.tracks[1:])


def _content(plan: Plan, rollouts: Sequence[Rollout], comparison_rollouts: Sequence[Rollout] = ()) -> _Content:
    rollouts, extra = list(rollouts), list(comparison_rollouts)
    names = rollout_names(rollouts + extra)
    running = any(is_running(r) for r in rollouts)
    comparison, notes = None, []
    ref_track = None
    if running:
        try:
            comparison = takeoff_comparison(rollouts + extra, names)
        except InputError as exc:
            notes.append(f"no takeoff comparison (Fig. 6): {exc}")
        else:
            notes += comparison.notes
        owners = dict(zip(names, rollouts + extra))
        ref = next((s for s in comparison.series if s.source == KIND_REFERENCE), None) if comparison else None
        if ref is not None:
            ref_track = _plan_track(comparison.plans[KIND_REFERENCE], takeoff_start_sim_s(owners[ref.rollout]), True)
        else:
            # Drawn from the first takeoff there was (none: from the start of the run).
            first = next((r for r in rollouts + extra if took_off(r)), None)
            notes.append("reference: the plan file's nominal plan (the rollout does not hold the plan it tracked)")
            ref_track = _plan_track(plan, 0.0 if first is None else takeoff_start_sim_s(first), True)
    rollout_tracks = tuple(_rollout_track(r, n, running) for r, n in zip(rollouts, names))
    tracks = (ref_track or _plan_track(plan),) + rollout_tracks
    colors = {n: _color(n, i) for i, n in enumerate(names)}
    robots = {tr.source: _robot(tr, r.scene_mjcf) for tr, r in zip(rollout_tracks, rollouts)}
    plots = {tr.source: _plot_values(tr, plan.reference.euler_seq) for tr in tracks}
    return _Content(plan=plan, tracks=tracks, trunk=robot_geoms(robot=plan.spec.robot), robots=robots, plots=plots,
                    comparison=comparison, colors=colors, notes=tuple(notes))


def _log_content(rec: rr.RecordingStream, c: _Content) -> None:
    plan, ref = c.plan, c.tracks[0]
    rec.send_recording_name(f"{plan.spec.name}: " + ", ".join(tr.source for tr in c.tracks))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    target = np.asarray(plan.reference.target_com_world_m, dtype=float).reshape(1, 3)
    points = np.vstack([np.vstack([tr.com_pos_m, *tr.extra_paths.values(), tr.feet_m.reshape(-1, 3)])
                        for tr in c.tracks] + [target])
    _log_terrain(rec, plan.spec.terrain, points)
    rec.log("world/target", rr.Points3D(target, colors=[_TARGET_COLOR], radii=[0.025], labels=["target"]),
            static=True)
    for tr in c.tracks:
        color = _REFERENCE_COLOR if tr is ref else c.colors[tr.source]
        _log_track(rec, tr, color, c.plots[tr.source])
        if tr is ref:
            _log_reference_body(rec, tr, c.trunk)
        else:
            _log_robot(rec, tr.source, tr.t_s, c.robots[tr.source], color, tr.takeoff_offset_s)
    if len(c.tracks) > 1 and c.tracks[1].limits is not None:
        _log_limits(rec, c.tracks[1].limits, c.tracks[1:], c.tracks[1].joint_names)
    if c.comparison is not None:
        _log_comparison(rec, c.comparison, c.colors)
    _log_events(rec, c.tracks, c.notes)


# --------------------------------------------------------------------------- public


def write_recording(path: Path, plan: Plan, rollouts: Sequence[Rollout] = (), *, spawn: bool = False,
                    connect: str | None = None, comparison_rollouts: Sequence[Rollout] = ()) -> Path:
    """Write the plan and its rollouts as a Rerun recording (``.rrd``) at ``path``; returns ``path``.

    The file is written to a temporary file next to ``path`` and renamed over it only once
    complete, so an error leaves any previous file untouched and no partial file behind.
    With ``spawn`` or ``connect`` the same recording (same recording id) is then streamed to
    a viewer too; the file is written either way.

    Args:
        path: the ``.rrd`` file to write; its parent folders are created.
        plan: the plan (its 500 Hz tracking plan, reference, terrain and prediction).
        rollouts: tracking rollouts of this plan, drawn and plotted beside it (may be empty).
            Running jumps' are drawn on the simulation time, with the Fig. 6 view.
        spawn: also start a Rerun viewer (the ``rerun`` executable) and stream to it.
        connect: also stream to a running viewer or proxy at this gRPC URL, e.g.
            ``rerun+http://127.0.0.1:9876/proxy``.
        comparison_rollouts: running rollouts of the same motion from other runs, drawn in the
            Fig. 6 view only (e.g. the open-loop run of another run folder).

    Raises:
        InputError: ``path`` does not end in ``.rrd``; ``connect`` is not a Rerun gRPC URL; a
            rollout cannot be drawn; or the viewer could not be reached within
            :data:`VIEWER_TIMEOUT_S` (the file has been written by then).
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise InputError(f"{path}: a recording must end in .rrd")
    if connect is not None:
        _grpc_sink(connect)                         # a bad URL fails before anything is written
    content = _content(plan, rollouts, comparison_rollouts)
    robot = plan.spec.robot
    blueprint = _blueprint(plan.reference.euler_seq, content.comparison, content.rollout_sources,
                           robot.leg_names, robot.joint_names)
    recording_id = uuid.uuid4().hex
    _write_file(path, content, blueprint, recording_id)
    if spawn or connect is not None:
        _stream_to_viewer(content, blueprint, recording_id, spawn=spawn, connect=connect, written=path)
    return path


def _grpc_sink(url: str | None) -> rr.GrpcSink:
    try:
        return rr.GrpcSink(url)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"--connect {url!r}: not a Rerun gRPC URL ({exc}); "
                         f"expected e.g. rerun+http://127.0.0.1:9876/proxy") from None


def _write_file(path: Path, content: _Content, blueprint: rrb.Blueprint, recording_id: str) -> None:
    """Log ``content`` into ``path`` atomically (:func:`jumpcli.atomic.atomic_path`)."""
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        try:
            rec.set_sinks(rr.FileSink(str(tmp)), default_blueprint=blueprint)
            _log_content(rec, content)
            rec.flush()
        finally:
            rec.disconnect()                        # closes the file and writes its footer


def _stream_to_viewer(content: _Content, blueprint: rrb.Blueprint, recording_id: str, *, spawn: bool,
                      connect: str | None, written: Path) -> None:
    """Send ``content`` to a spawned and/or a running viewer, waiting at most VIEWER_TIMEOUT_S."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    where = " and ".join(([f"the spawned viewer (port {VIEWER_PORT})"] if spawn else [])
                         + ([connect] if connect is not None else []))
    try:
        sinks = []
        if spawn:
            rr.spawn(port=VIEWER_PORT, connect=False, recording=rec)
            sinks.append(_grpc_sink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"))
        if connect is not None:
            sinks.append(_grpc_sink(connect))
        rec.set_sinks(*sinks, default_blueprint=blueprint)
        _log_content(rec, content)
        rec.flush(timeout_sec=VIEWER_TIMEOUT_S)
    except RuntimeError as exc:
        raise InputError(f"could not stream the recording to {where}: {exc} (the file {written} was written)") from None
    finally:
        rec.disconnect()
