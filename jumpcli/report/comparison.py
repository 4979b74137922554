"""The paper's Fig. 6 as data: a running jump's takeoff, reference vs VBOC vs open loop vs the optimisation.

Plain numpy, no plotting: :mod:`jumpcli.report.recording` draws it in the Rerun recording and
:mod:`jumpcli.report.figures` as a PNG (``jumpcli report --figure``).

Every curve is on its own run's takeoff clock: ``t_s`` is the time since the start of that
run's takeoff (the tracked plan's t = 0, the tick the takeoff controller took over), from 0
to :data:`COMPARISON_WINDOW_S`. The quantities (:data:`QUANTITIES`, world frame, SI units but
the pitch and its rate in degrees) are COM position x and z, COM velocity x and z, the pitch (the
Euler angle about the body y axis in the plan's Euler sequence, unwrapped, deg) and the pitch
rate (the body-frame angular velocity about y, deg/s). Kinds of curve (:class:`Series`):

- ``reference``: the reference trajectory the optimisation starts from (docs/method.md sec. 2,
  :class:`jumpcli.plan.reference.Reference`) at its knots over the takeoff, then its ballistic
  flight to its touchdown on the target (the flight the reference was built for);
- ``optimization``: the NLP's solution at its knots over the takeoff (the 500 Hz plan the
  controllers track is its linear interpolation);
- ``rollout``: what the simulated robot did, every control tick (the trunk's measured
  rotation and body rate, the whole robot's COM).

Which plan. A running jump plans its takeoff during the run, from the state predicted at
the start of the takeoff cycle; the run folder's plan file holds only the nominal plan. The
rollout keeps the plan it tracked (:attr:`jumpcli.run.rollout.Rollout.tracked_plan`), and that is
the plan drawn here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from jumpcli.plan import so3
from jumpcli.constants import GRAVITY_WORLD_MPS2
from jumpcli.errors import InputError
from jumpcli.plan.euler import euler_from_rotation, unwrap_euler

if TYPE_CHECKING:
    from jumpcli.plan.motion import Obstacle
    from jumpcli.plan.planner import Plan
    from jumpcli.run.rollout import Rollout

__all__ = [
    "COMPARISON_WINDOW_S",
    "FIG6_LAYOUT",
    "KIND_OPTIMIZATION",
    "KIND_REFERENCE",
    "KIND_ROLLOUT",
    "QUANTITIES",
    "QUANTITY_LABELS",
    "Series",
    "TakeoffComparison",
    "controller_label",
    "is_running",
    "rollout_names",
    "takeoff_comparison",
    "takeoff_start_sim_s",
    "took_off",
    "tracked_plan",
]

COMPARISON_WINDOW_S: float = 1.0
"""The comparison's span from the start of takeoff, s (the paper's Fig. 6 shows about 1 s)."""

QUANTITIES: tuple[str, ...] = ("com_x_m", "com_z_m", "vel_x_mps", "vel_z_mps", "pitch_deg", "pitch_rate_degps")
QUANTITY_LABELS: dict[str, str] = {
    "com_x_m": "COM x (m)", "com_z_m": "COM z (m)",
    "vel_x_mps": "COM velocity x (m/s)", "vel_z_mps": "COM velocity z (m/s)",
    "pitch_deg": "pitch (deg)", "pitch_rate_degps": "pitch rate (deg/s)",
}
FIG6_LAYOUT: tuple[tuple[str, ...], ...] = (("com_x_m", "com_z_m", "pitch_deg"),
                                            ("vel_x_mps", "vel_z_mps", "pitch_rate_degps"))
"""The paper's panels: positions and pitch on top, their rates below (the PNG and the recording's tab)."""
KIND_REFERENCE: str = "reference"
KIND_OPTIMIZATION: str = "optimization"
KIND_ROLLOUT: str = "rollout"

_LABELS: dict[str, str] = {"vboc": "VBOC", "open-loop": "Open loop"}


@dataclass(frozen=True, eq=False)
class Series:
    """One curve per quantity of the comparison, k samples.

    Attributes:
        source: its name in entity paths (``reference``, ``optimization``, ``vboc``, ``open_loop``;
            a second distinct plan's curves are ``reference_<rollout>``, ``optimization_<rollout>``).
        label: the legend's text ("Reference", "Optimization", "VBOC", "Open loop").
        kind: :data:`KIND_REFERENCE`, :data:`KIND_OPTIMIZATION` or :data:`KIND_ROLLOUT`.
        rollout: the rollout's source name (for a plan's curves: the first rollout that tracked it);
            controller: that rollout's controller (``vboc``, ``open-loop``).
        takeoff_start_sim_s: the simulation time of ``t_s = 0`` (0 at the start of the run's stand), s.
        t_s: (k,) time since the start of the run's takeoff, s, increasing, within the window.
        values: :data:`QUANTITIES` name -> (k,) values (m, m/s, deg, deg/s; world frame, body rate).
        touchdown_t_s: its touchdown on the same clock, s (a rollout's measured one, the reference's
            predicted one; None: none, or not for this kind).
        failure: a rollout that failed: what went wrong first (its metrics' first failure); else None.
    """

    source: str
    label: str
    kind: str
    rollout: str
    controller: str
    takeoff_start_sim_s: float
    t_s: np.ndarray
    values: dict[str, np.ndarray]
    touchdown_t_s: float | None = None
    failure: str | None = None


@dataclass(frozen=True, eq=False)
class TakeoffComparison:
    """Fig. 6 of one running motion: its series (plans' first, then the rollouts') and why any is missing.

    ``euler_seq`` is the plan's Euler sequence the pitch is read in; ``window_s`` the span from
    takeoff, s; ``plans`` maps a plan's reference series name to the recovered plan; ``obstacle``
    the motion's :class:`jumpcli.plan.motion.Obstacle` (world x from the robot's start, m).
    """

    motion: str
    euler_seq: str
    window_s: float
    series: tuple[Series, ...]
    notes: tuple[str, ...]
    plans: dict[str, Plan] = dataclasses.field(default_factory=dict)
    obstacle: Obstacle | None = None

    def of_kind(self, kind: str) -> tuple[Series, ...]:
        return tuple(s for s in self.series if s.kind == kind)


# --------------------------------------------------------------------------- rollouts


def is_running(rollout: Rollout) -> bool:
    """Whether ``rollout`` is a running jump's (it carries a ``run`` record)."""
    return getattr(rollout, "run", None) is not None


def took_off(rollout: Rollout) -> bool:
    """Whether a running rollout reached its takeoff (not refused, not fallen in the run-up)."""
    from jumpcli.run.rollout import PHASE_TAKEOFF

    return is_running(rollout) and bool(np.any(np.asarray(rollout.phase) == PHASE_TAKEOFF))


def takeoff_start_sim_s(rollout: Rollout) -> float:
    """Simulation time of the rollout's first takeoff tick (the plan's t = 0), s; 0 at the first tick's start.

    For a rollout that never took off, the time just after its last tick.
    """
    t = np.asarray(rollout.t_s, dtype=float)
    t0 = float(t[0]) if len(t) else 0.0
    k = int(rollout.takeoff_start)
    return float(t[k]) if 0 <= k < len(t) else t0 + k * float(rollout.ctrl_dt_s)


def controller_label(controller: str) -> str:
    """The legend text of a controller: "VBOC", "Open loop", else its registry name."""
    return _LABELS.get(controller, controller)


def rollout_names(rollouts: Sequence[Rollout]) -> list[str]:
    """Entity-path names of rollouts: the controller, lower case, other characters as ``_``; repeats ``_2``, ``_3``.

    (The rule of :func:`jumpcli.report.recording.source_name`; the recording names its sources by this.)
    """
    import re

    names: list[str] = []
    for r in rollouts:
        base = re.sub(r"[^0-9a-zA-Z]+", "_", r.controller.strip()).strip("_").lower() or "rollout"
        if base in (KIND_REFERENCE, KIND_OPTIMIZATION):
            base = f"{base}_controller"
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


# --------------------------------------------------------------------------- the tracked plan


def _where(rollout: Rollout) -> str:
    return f"{rollout.controller} rollout of {rollout.motion}"


def tracked_plan(rollout: Rollout) -> Plan:
    """The plan a running rollout tracked (planned during the run, kept in the rollout).

    Raises:
        InputError: not a running rollout, one without a takeoff, or one written before rollouts
            kept their tracked plan.
    """
    where = _where(rollout)
    if not is_running(rollout):
        raise InputError(f"{where}: not a running jump (its plan is the plan file's)")
    if not took_off(rollout):
        raise InputError(f"{where}: the jump was {rollout.run.get('jump') or 'not made'}: no takeoff, no plan tracked")
    if rollout.tracked_plan is None:
        raise InputError(f"{where}: the rollout does not hold the plan it tracked (written by an older jumpcli); "
                         f"re-run it with `jumpcli track`")
    return rollout.tracked_plan


def _pitch(R: np.ndarray, seq: str) -> np.ndarray:
    """(n,) pitch, deg: the Euler angle about body y in ``seq``, unwrapped along the (n, 3, 3) rotations."""
    if len(R) == 0:
        return np.zeros(0)
    euler = unwrap_euler(np.array([euler_from_rotation(r, seq) for r in R]))
    return np.degrees(euler[:, seq.index("y")])


def _values(pos: np.ndarray, vel: np.ndarray, pitch_deg: np.ndarray, omega_body: np.ndarray) -> dict[str, np.ndarray]:
    return {"com_x_m": pos[:, 0].copy(), "com_z_m": pos[:, 2].copy(), "vel_x_mps": vel[:, 0].copy(),
            "vel_z_mps": vel[:, 2].copy(), "pitch_deg": np.asarray(pitch_deg, dtype=float).copy(),
            "pitch_rate_degps": np.degrees(omega_body[:, 1])}


def _rollout_series(rollout: Rollout, name: str, label: str, seq: str, window_s: float) -> Series:
    t = np.asarray(rollout.t_takeoff_s, dtype=float)
    half = 0.5 * float(rollout.ctrl_dt_s)
    sel = np.flatnonzero((t >= -half) & (t <= window_s + half))
    m = rollout.metrics
    return Series(source=name, label=label, kind=KIND_ROLLOUT, rollout=name, controller=rollout.controller,
                  takeoff_start_sim_s=takeoff_start_sim_s(rollout), t_s=t[sel],
                  values=_values(rollout.com_pos_m[sel], rollout.com_vel_mps[sel],
                                 _pitch(rollout.R_world_body[sel], seq), rollout.omega_body_radps[sel]),
                  touchdown_t_s=None if m.touchdown_time_s is None else float(m.touchdown_time_s),
                  failure=None if m.success else (m.failures[0] if m.failures else f"simulation {rollout.status}"))


def _reference_series(plan: Plan, source: str, label: str, rollout: Rollout, name: str, window_s: float,
                      step_s: float) -> Series:
    """The plan's reference (sec. 2) at its knots, then its ballistic flight to touchdown (within the window)."""
    ref = plan.reference
    seq = ref.euler_seq
    x = np.asarray(ref.x_ref, dtype=float)                       # (N, 12): p, euler, v, omega_body
    t_k = np.asarray(ref.t_knots_s, dtype=float)
    T, dT = float(t_k[-1]), float(ref.flight_time_s)
    tau = np.arange(step_s, min(dT, window_s - T) + 1e-12, step_s)
    if tau.size and tau[-1] < min(dT, window_s - T) - 1e-9:
        tau = np.append(tau, min(dT, window_s - T))
    p_lo, v_lo, w_lo = x[-1, 0:3], x[-1, 6:9], x[-1, 9:12]
    pos = p_lo + np.outer(tau, v_lo) + 0.5 * np.outer(tau**2, GRAVITY_WORLD_MPS2)
    vel = v_lo + np.outer(tau, GRAVITY_WORLD_MPS2)
    # Eq. 16: the rotation about the motion's axis goes on at the liftoff rate through the flight.
    axis = np.asarray(ref.axis_body, dtype=float)
    rate = float(w_lo @ axis)
    theta_lo = float(ref.angle_total_rad) - rate * dT
    euler_flight = np.array([euler_from_rotation(so3.exp((theta_lo + rate * s) * axis), seq) for s in tau])
    euler = unwrap_euler(np.vstack([x[:, 3:6], euler_flight.reshape(-1, 3)]))     # on the takeoff's branch
    values = _values(np.vstack([x[:, 0:3], pos]), np.vstack([x[:, 6:9], vel]),
                     np.degrees(euler[:, seq.index("y")]),
                     np.vstack([x[:, 9:12], np.repeat(w_lo[None, :], len(tau), axis=0)]))
    t = np.concatenate([t_k, T + tau])
    keep = t <= window_s + 1e-9
    return Series(source=source, label=label, kind=KIND_REFERENCE, rollout=name, controller=rollout.controller,
                  takeoff_start_sim_s=takeoff_start_sim_s(rollout), t_s=t[keep],
                  values={q: v[keep] for q, v in values.items()}, touchdown_t_s=T + dT)


def _optimization_series(plan: Plan, source: str, label: str, rollout: Rollout, name: str,
                         window_s: float) -> Series:
    """The NLP solution at its knots (p, Euler angles in the plan's sequence, v, body omega)."""
    X = np.asarray(plan.X, dtype=float)
    t = np.asarray(plan.t_knots_s, dtype=float)
    seq = plan.reference.euler_seq
    keep = t <= window_s + 1e-9
    values = _values(X[:, 0:3], X[:, 6:9], np.degrees(X[:, 3 + seq.index("y")]), X[:, 9:12])
    return Series(source=source, label=label, kind=KIND_OPTIMIZATION, rollout=name, controller=rollout.controller,
                  takeoff_start_sim_s=takeoff_start_sim_s(rollout), t_s=t[keep],
                  values={q: v[keep] for q, v in values.items()})


def takeoff_comparison(rollouts: Sequence[Rollout], names: Sequence[str] | None = None, *,
                       window_s: float = COMPARISON_WINDOW_S) -> TakeoffComparison:
    """Fig. 6 of the running rollouts among ``rollouts`` (all of one motion; static ones are left out).

    Args:
        rollouts: rollouts of one or more runs; those of a running jump that took off are compared.
        names: their entity-path names (default :func:`rollout_names`).
        window_s: the span from each run's takeoff start, s.

    Returns:
        The series: for each distinct tracked plan its reference and optimisation (the first
        plan's named ``reference`` and ``optimization``), then each rollout's. A rollout whose
        plan cannot be recovered keeps its own curves; ``notes`` says why its plan is missing.

    Raises:
        InputError: no running jump that took off among them, or running jumps of more than one motion.
    """
    rollouts = list(rollouts)
    names = list(names) if names is not None else rollout_names(rollouts)
    if len(names) != len(rollouts):
        raise ValueError("takeoff_comparison: one name per rollout")
    running = [(n, r) for n, r in zip(names, rollouts) if is_running(r)]
    jumped = [(n, r) for n, r in running if took_off(r)]
    if not jumped:
        if running:
            outcome = ", ".join(sorted({str(r.run.get("jump")) for _, r in running}))
            raise InputError(f"no running jump took off among the given runs ({len(running)} running rollout(s) of "
                             f"{running[0][1].motion}: {outcome}): nothing to compare over a takeoff")
        motions = ", ".join(sorted({r.motion for r in rollouts})) or "none"
        raise InputError(f"no running jump among the given runs (motions: {motions}); the takeoff comparison "
                         f"(Fig. 6) needs a running motion such as trot_gap tracked with `jumpcli track`")
    motions = sorted({(r.motion, r.motion_sha256) for _, r in jumped})
    if len(motions) > 1:
        listed = ", ".join(dict.fromkeys(m for m, _ in motions))
        if len({m for m, _ in motions}) < len(motions):
            listed += "; one name from different motion files"
        raise InputError(f"the given runs hold running jumps of {len(motions)} motions ({listed}); the takeoff "
                         f"comparison takes one: report them apart")
    notes: list[str] = []
    plan_series: list[Series] = []
    plans: dict[str, Plan] = {}
    seq = None
    for name, r in jumped:
        try:
            plan = tracked_plan(r)
        except InputError as exc:
            notes.append(f"{exc}; its reference and optimisation are not drawn")
            continue
        seq = seq or plan.reference.euler_seq
        same = next((k for k, p in plans.items() if p is plan or np.array_equal(p.X, plan.X)), None)
        if same is not None:
            continue
        first = not plans
        ref_name = KIND_REFERENCE if first else f"{KIND_REFERENCE}_{name}"
        opt_name = KIND_OPTIMIZATION if first else f"{KIND_OPTIMIZATION}_{name}"
        suffix = "" if first else f" ({controller_label(r.controller)})"
        plans[ref_name] = plan
        plan_series.append(_reference_series(plan, ref_name, f"Reference{suffix}", r, name, window_s,
                                             float(r.ctrl_dt_s)))
        plan_series.append(_optimization_series(plan, opt_name, f"Optimization{suffix}", r, name, window_s))
    from jumpcli.plan.motion import motion_from_text

    spec = motion_from_text(jumped[0][1].motion_text, jumped[0][1].motion_source)
    if seq is None:
        from jumpcli.plan.euler import sequence_for_axis

        seq = sequence_for_axis(spec.rotation.axis_body)
    labels = [controller_label(r.controller) for _, r in jumped]
    rollout_series = [_rollout_series(r, n, lab if labels.count(lab) == 1 else f"{lab} ({n})", seq, window_s)
                      for (n, r), lab in zip(jumped, labels)]
    for n, r in running:
        if not took_off(r):
            notes.append(f"{_where(r)}: the jump was {r.run.get('jump')}: no takeoff to compare")
    return TakeoffComparison(motion=jumped[0][1].motion, euler_seq=seq, window_s=float(window_s),
                             series=tuple(plan_series + rollout_series), notes=tuple(notes), plans=plans,
                             obstacle=spec.obstacle)
