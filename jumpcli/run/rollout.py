"""A tracking rollout: the per-tick record, its file, and its replay.

The rollout file is an ``.npz`` like the plan file (:mod:`jumpcli.plan.planfile`), of kind
:data:`ROLLOUT_KIND` and schema :data:`ROLLOUT_SCHEMA_VERSION`:

* ``header``: a 0-d unicode array holding a JSON object: ``kind``, ``schema_version``,
  ``jumpcli_version``, ``dependencies``, ``created_utc``, ``motion`` (name, source, sha256,
  full text of the motion file), ``plan_path`` (or null), ``controller``, ``options`` (every
  :class:`jumpcli.run.track.TrackOptions` field), ``tuning`` (the gains and phase limits
  used), ``status``, ``status_message``, ``metrics`` (:class:`jumpcli.run.metrics.TrackMetrics`),
  ``phases`` (code -> name), the scalars of :class:`Rollout` below;
* ``scene_mjcf``: a 0-d unicode array, the complete MJCF the run simulated (robot, terrain,
  friction, mass changes), self-contained: ``mujoco.MjModel.from_xml_string`` loads it;
* one array per per-tick field of :class:`Rollout`, named ``tick.<field>``.

Tick ``i`` covers simulated time ``[t_s[i], t_s[i] + ctrl_dt_s)``: the state arrays are
measured at its start, the torques and the push are held through it. Replaying is thus:
set ``qpos[0], qvel[0]``, then for every tick apply ``push_force_n[i]`` and
``tau_applied_nm[i]`` for ``n_substeps`` physics steps (:func:`replay`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jumpcli.atomic import check_writable
from jumpcli.errors import PlanFileError
from jumpcli.run.metrics import TrackMetrics, compute_metrics, find_events
from jumpcli.plan.planfile import (check_array, check_scalar, checked_header, file_header, plan_from_arrays, plan_to_arrays,
                              read_header, write_atomic)

__all__ = [
    "PHASES",
    "PHASE_SETTLE",
    "PHASE_TAKEOFF",
    "PHASE_FLIGHT",
    "PHASE_LANDING",
    "PHASE_RUNUP",
    "PHASE_GAIT",
    "ROLLOUT_KIND",
    "ROLLOUT_SCHEMA_VERSION",
    "ReplayResult",
    "Rollout",
    "load_rollout",
    "replay",
    "rollout_summary",
    "save_rollout",
]

ROLLOUT_KIND: str = "jumpcli-rollout"
ROLLOUT_SCHEMA_VERSION: int = 1

PHASE_SETTLE: int = 0
PHASE_TAKEOFF: int = 1
PHASE_FLIGHT: int = 2
PHASE_LANDING: int = 3
# Running jumps (jumpcli.run.running): the gait before the takeoff cycle, and the gait resumed after landing.
PHASE_RUNUP: int = 4
PHASE_GAIT: int = 5
PHASES: dict[int, str] = {PHASE_SETTLE: "settle", PHASE_TAKEOFF: "takeoff", PHASE_FLIGHT: "flight",
                          PHASE_LANDING: "landing", PHASE_RUNUP: "run-up", PHASE_GAIT: "gait"}

# Per-tick fields of Rollout, in file order (n = number of control ticks).
TICK_FIELDS: tuple[str, ...] = (
    "t_s", "phase", "qpos", "qvel", "tau_cmd_nm", "tau_applied_nm", "saturated_joints",
    "forces_planned_n", "forces_cmd_n", "forces_measured_n", "foot_contact", "body_contact", "trunk_contact",
    "com_pos_m", "com_vel_mps", "R_world_body", "omega_body_radps", "feet_m", "push_force_n",
    "error_state", "orientation_error_deg", "qp_failed", "qp_iterations", "tick_time_us",
    "strike", "strike_pos_m", "R_control_world_body",
)
# Tick fields absent from older files, and their value then: (fill value, dtype, shape per tick).
_TICK_OPTIONAL: dict[str, tuple[Any, Any, tuple[int, ...]]] = {"R_control_world_body": (np.nan, float, (3, 3)),
                                                               "strike": (-1, np.int16, ()),
                                                               "strike_pos_m": (0.0, float, (3,))}


@dataclass(frozen=True, eq=False)
class Rollout:
    """One closed-loop run of a plan in MuJoCo, tick by tick.

    Scalars:
        motion: the motion's name; motion_source, motion_sha256, motion_text: its file.
        plan_path: the plan file tracked, if it came from one (else None).
        controller: registry name ("vboc", "open-loop").
        options: the validated :class:`jumpcli.run.track.TrackOptions` as a dict.
        tuning: the gains and phase limits used, as a dict.
        status: "ok", "diverged" or "controller_failed" (a plugin's controller raised or returned an
            unusable command); status_message: why it ended early ("" if it did not).
        metrics: :class:`jumpcli.run.metrics.TrackMetrics`.
        scene_mjcf: the self-contained MJCF simulated.
        ctrl_dt_s: control period, s; n_substeps: physics steps per tick.
        takeoff_start: index of the first takeoff tick (the plan's t = 0); the number of ticks if the
            run never took off (a running jump the trigger refused).
        target_landing_m (3,), start_com_m (3,): the plan's landing target and initial COM.
        planned_liftoff_vel_mps (3,), planned_liftoff_time_s: the plan's liftoff prediction.
        final_qpos, final_qvel: the state after the last tick.
        wall_time_s: wall-clock duration of the simulation loop.
        run: a running jump's record (:mod:`jumpcli.run.running`: gait, speed, trigger, planning
            times, on time / late / refused, the planning attempts), None for a static jump.
        liftoff_after: the first tick a liftoff may be seen at (the takeoff's liftoff gate,
            :meth:`jumpcli.control.takeoff_phase.TakeoffPhase.liftoff_gate_open`); None: ``takeoff_start``.
        support_window_s: the support judged 1 s after touchdown is that of the feet down
            over this window (a gait running on after landing); 0: at that tick only.
        strike_labels: what each ``strike`` index means ("HR_shank struck hurdle 'h'").
        landing_region: the landing surface the touchdown must be on (the flat patch of the
            terrain holding the target, :meth:`jumpcli.plan.terrain.SupportPatch.as_dict`); None:
            anywhere (flat ground).
        effective: the values the simulation really used where the options leave them open:
            ``friction_mu`` and its ``friction_source`` (``"motion physics.mu"`` when
            ``options.friction_mu`` is None), ``robot_mass_kg`` (:func:`jumpcli.run.track.simulation_for`).
        robot: the robot simulated, as its description records it
            (:meth:`jumpcli.robots.description.RobotDescription.record`: name, robot file, MJCF and its
            SHA-256, trunk, legs); None in files written before robots were data (the Mini Cheetah).
        replans: a replanning controller's replans (``vboc-replan``, :class:`jumpcli.control.replan.ReplanRecord`
            as dicts: ``t_s`` on the takeoff's clock, ``status`` accepted / dropped / failed, ``cpu_ms``,
            ``wall_ms``, ``nlp_ms``, ``iterations``, ``charged_s``, ``ready_s``, ``intervals``, ``landing_m``
            (3,) and ``com_path_m`` (intervals + 1, 3) of the new plan or null, ``message``, ``used_from_s``,
            ``mass_scale``: the robot's mass it planned for, a multiple of the model's, ``mu``: the ground's
            friction it planned for, ``started_s``: when the planner started it);
            None for a controller that does not replan.
        tracked_plan: the :class:`jumpcli.plan.planner.Plan` the takeoff tracked when it is not the
            plan file's (a running jump plans it during the run), else None. Stored in the file
            (``tracked.*`` arrays, the plan file's layout).

    Per tick (n rows; world frame unless said, forces are the ground's ON the robot):
        t_s: simulated time at the tick's start, s (0 at the start of settle).
        phase: PHASES code. qpos (n, nq), qvel (n, nv): MuJoCo's state at the tick's start.
        tau_cmd_nm (n, 12): torques asked for; tau_applied_nm (n, 12): after clipping to the
            motor limits; saturated_joints (n,): how many were clipped.
        forces_planned_n, forces_cmd_n (n, 4, 3): the plan's and the controller's (QP) forces,
            zero outside takeoff; forces_measured_n (n, 4, 3): MuJoCo's contact forces of the tick's first physics
            step (the tick's torques applied at its state).
        foot_contact (n, 4), body_contact (n,): terrain contact of the feet / of any other robot geom
            (trunk, thighs, shanks); trunk_contact (n,): of the trunk itself.
        com_pos_m, com_vel_mps (n, 3): whole-robot COM; R_world_body (n, 3, 3) trunk rotation;
            omega_body_radps (n, 3) body-frame angular velocity; feet_m (n, 4, 3) contact points.
        push_force_n (n, 3): external disturbance force on the trunk during the tick.
        error_state (n, 24), orientation_error_deg (n,): the controller's error state and
            geodesic orientation error about the plan (NaN outside takeoff).
        R_control_world_body (n, 3, 3): the attitude the takeoff controller saw, body to world (the
            whole robot's, integrated from its average angular velocity, delayed and noisy as the
            controller saw it; NaN outside takeoff).
        qp_failed (n,), qp_iterations (n,): the QP's outcome (False / 0 outside takeoff).
        tick_time_us (n,): wall time of state-in-to-torques-out at takeoff ticks (NaN elsewhere).
        strike (n,): the robot's first contact with an obstacle at the tick
            (:meth:`jumpcli.sim.simulation.Simulation.obstacle_strikes`), an index into
            ``strike_labels`` ("HR_shank struck hurdle 'h'"), -1 for none; strike_pos_m (n, 3)
            its contact point.
    """

    motion: str
    motion_source: str
    motion_sha256: str
    motion_text: str
    plan_path: str | None
    controller: str
    options: dict[str, Any]
    tuning: dict[str, Any]
    status: str
    status_message: str
    metrics: TrackMetrics
    scene_mjcf: str
    ctrl_dt_s: float
    n_substeps: int
    takeoff_start: int
    target_landing_m: np.ndarray
    start_com_m: np.ndarray
    planned_liftoff_vel_mps: np.ndarray
    planned_liftoff_time_s: float
    final_qpos: np.ndarray
    final_qvel: np.ndarray
    wall_time_s: float
    t_s: np.ndarray
    phase: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    tau_cmd_nm: np.ndarray
    tau_applied_nm: np.ndarray
    saturated_joints: np.ndarray
    forces_planned_n: np.ndarray
    forces_cmd_n: np.ndarray
    forces_measured_n: np.ndarray
    foot_contact: np.ndarray
    body_contact: np.ndarray
    trunk_contact: np.ndarray
    com_pos_m: np.ndarray
    com_vel_mps: np.ndarray
    R_world_body: np.ndarray
    omega_body_radps: np.ndarray
    feet_m: np.ndarray
    push_force_n: np.ndarray
    error_state: np.ndarray
    orientation_error_deg: np.ndarray
    R_control_world_body: np.ndarray
    qp_failed: np.ndarray
    qp_iterations: np.ndarray
    tick_time_us: np.ndarray
    strike: np.ndarray
    strike_pos_m: np.ndarray
    strike_labels: tuple[str, ...] = ()
    landing_region: dict[str, Any] | None = None
    effective: dict[str, Any] | None = None
    run: dict[str, Any] | None = None
    liftoff_after: int | None = None
    support_window_s: float = 0.0
    robot: dict[str, Any] | None = None
    replans: list[dict[str, Any]] | None = None
    tracked_plan: Any = None

    @property
    def n_ticks(self) -> int:
        return len(self.t_s)

    @property
    def robot_description(self) -> Any:
        """The :class:`jumpcli.robots.description.RobotDescription` simulated (the default robot for files
        that record none)."""
        from jumpcli.robots.description import RobotDescription, default_robot

        return default_robot() if self.robot is None else RobotDescription.from_record(self.robot, "rollout")

    @property
    def robot_name(self) -> str:
        return "mini_cheetah" if self.robot is None else str(self.robot.get("name"))

    @property
    def t_takeoff_s(self) -> np.ndarray:
        """(n,) time since the start of takeoff, s (negative while settling)."""
        return (np.arange(self.n_ticks) - self.takeoff_start) * self.ctrl_dt_s


def score(rollout_fields: dict[str, Any], status: str, wall_time_s: float) -> TrackMetrics:
    """Metrics of a rollout given as a dict of its fields (used by the tracker and by :func:`load_rollout`)."""
    f = rollout_fields
    return compute_metrics(
        status=status, ctrl_dt_s=f["ctrl_dt_s"], takeoff_start=f["takeoff_start"], foot_contact=f["foot_contact"],
        body_contact=f["body_contact"], trunk_contact=f["trunk_contact"], com_pos_m=f["com_pos_m"],
        com_vel_mps=f["com_vel_mps"],
        R_world_body=f["R_world_body"], feet_m=f["feet_m"], orientation_error_deg=f["orientation_error_deg"],
        saturated_joints=f["saturated_joints"], qp_failed=f["qp_failed"], tick_time_us=f["tick_time_us"],
        target_landing_m=f["target_landing_m"], start_com_m=f["start_com_m"],
        planned_liftoff_vel_mps=f["planned_liftoff_vel_mps"], planned_liftoff_time_s=f["planned_liftoff_time_s"],
        wall_time_s=wall_time_s,
        liftoff_after=f.get("liftoff_after"), strike=f["strike"], strike_pos_m=f["strike_pos_m"],
        strike_labels=tuple(f.get("strike_labels") or ()), landing_region=f.get("landing_region"),
        no_jump_reason=_no_jump_reason(f.get("run")), status_message=str(f.get("status_message") or ""),
        support_window_ticks=int(round(float(f.get("support_window_s") or 0.0) / f["ctrl_dt_s"])))


def _no_jump_reason(run: dict[str, Any] | None) -> str | None:
    """A running jump the trigger refused: the first of its notes (what stopped it), else None."""
    if not run or run.get("jump") != "refused":
        return None
    notes = run.get("notes") or []
    return str(notes[0]) if notes else "the jump was refused"


# --------------------------------------------------------------------------- file

_HEADER_SCALARS: tuple[str, ...] = (
    "motion", "motion_source", "motion_sha256", "motion_text", "plan_path", "controller", "options", "tuning",
    "status", "status_message", "ctrl_dt_s", "n_substeps", "takeoff_start", "planned_liftoff_time_s", "wall_time_s",
)
_HEADER_ARRAYS: tuple[str, ...] = ("target_landing_m", "start_com_m", "planned_liftoff_vel_mps", "final_qpos",
                                   "final_qvel")
# Key prefix of the tracked plan's arrays in a rollout file.
_TRACKED: str = "tracked."
# Header scalars with a default (absent from files written before running jumps).
_HEADER_OPTIONAL: dict[str, Any] = {"run": None, "liftoff_after": None, "support_window_s": 0.0,
                                    "strike_labels": (), "landing_region": None, "effective": None, "robot": None,
                                    "replans": None}


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def check_rollout_path(path: Path) -> Path:
    """Refuse, before simulating, a rollout path that does not end in ``.npz`` or cannot be written."""
    return check_writable(path, "a rollout file", (".npz",))


def save_rollout(rollout: Rollout, path: Path) -> Path:
    """Write ``rollout`` to ``path`` (``.npz``) atomically; returns the path."""
    path = check_rollout_path(Path(path))
    header = file_header(ROLLOUT_KIND, ROLLOUT_SCHEMA_VERSION)
    header["phases"] = {str(k): v for k, v in PHASES.items()}
    header["metrics"] = rollout.metrics.as_dict()
    for name in _HEADER_SCALARS + _HEADER_ARRAYS + tuple(_HEADER_OPTIONAL):
        header[name] = _jsonable(getattr(rollout, name))
    arrays = {f"tick.{name}": np.asarray(getattr(rollout, name)) for name in TICK_FIELDS}
    arrays["scene_mjcf"] = np.array(rollout.scene_mjcf)
    arrays["header"] = np.array(json.dumps(header, allow_nan=True))
    if rollout.tracked_plan is not None:
        arrays.update({f"{_TRACKED}{k}": v for k, v in plan_to_arrays(rollout.tracked_plan).items()})
    write_atomic(path, arrays)
    return path


def _read_header(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    return read_header(path, ROLLOUT_KIND, ROLLOUT_SCHEMA_VERSION, "re-run it with `jumpcli track`")


# Header scalars: their types (as check_scalar reads them).
_HEADER_TYPES: dict[str, str] = {
    "motion": "str", "motion_source": "str", "motion_sha256": "str", "motion_text": "str", "plan_path": "str | None",
    "controller": "str", "options": "dict", "tuning": "dict", "status": "str", "status_message": "str",
    "ctrl_dt_s": "float", "n_substeps": "int", "takeoff_start": "int", "planned_liftoff_time_s": "float",
    "wall_time_s": "float", "run": "dict | None", "liftoff_after": "int | None", "support_window_s": "float",
    "strike_labels": "list", "landing_region": "dict | None", "effective": "dict | None", "robot": "dict | None",
    "replans": "list | None",
}
_STATUSES: tuple[str, ...] = ("ok", "diverged", "controller_failed")
# Tick fields that are NaN by design outside takeoff (no error state, no controller tick).
_TICK_NAN_OK: frozenset[str] = frozenset({"error_state", "orientation_error_deg", "tick_time_us",
                                          "R_control_world_body"})


def _tick_shapes(n: int, nq: int, nv: int) -> dict[str, tuple[tuple[int, ...], str]]:
    """Expected shape and dtype kind of each tick field of a rollout of ``n`` ticks."""
    from jumpcli.constants import N_FEET
    from jumpcli.plan.linearize import N_STATE

    f, j = N_FEET, 3 * N_FEET
    return {
        "t_s": ((n,), "f"), "phase": ((n,), "i"), "qpos": ((n, nq), "f"), "qvel": ((n, nv), "f"),
        "tau_cmd_nm": ((n, j), "f"), "tau_applied_nm": ((n, j), "f"), "saturated_joints": ((n,), "i"),
        "forces_planned_n": ((n, f, 3), "f"), "forces_cmd_n": ((n, f, 3), "f"), "forces_measured_n": ((n, f, 3), "f"),
        "foot_contact": ((n, f), "b"), "body_contact": ((n,), "b"), "trunk_contact": ((n,), "b"),
        "com_pos_m": ((n, 3), "f"), "com_vel_mps": ((n, 3), "f"), "R_world_body": ((n, 3, 3), "f"),
        "omega_body_radps": ((n, 3), "f"), "feet_m": ((n, f, 3), "f"), "push_force_n": ((n, 3), "f"),
        "error_state": ((n, N_STATE), "f"), "orientation_error_deg": ((n,), "f"), "qp_failed": ((n,), "b"),
        "qp_iterations": ((n,), "i"), "tick_time_us": ((n,), "f"), "strike": ((n,), "i"),
        "R_control_world_body": ((n, 3, 3), "f"),
        "strike_pos_m": ((n, 3), "f"),
    }


def _check_rollout_fields(path: Path, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The :class:`Rollout` fields of a read file, every one checked (type, shape, dtype, finite)."""
    where = str(path)
    fields: dict[str, Any] = {}
    for name, typ in _HEADER_TYPES.items():
        if name not in header and name in _HEADER_OPTIONAL:
            fields[name] = _HEADER_OPTIONAL[name]
            continue
        if name not in header:
            raise PlanFileError(f"{where}: header.{name}: missing")
        fields[name] = check_scalar(header[name], typ, f"{where}: header.{name}")
    fields["strike_labels"] = tuple(str(x) for x in fields["strike_labels"] or ())
    if fields["replans"] is not None:
        fields["replans"] = [_checked_replan(r, f"{where}: header.replans[{n}]") for n, r in enumerate(fields["replans"])]
    if fields["robot"] is not None:
        from jumpcli.errors import InputError
        from jumpcli.robots.description import RobotDescription

        try:
            RobotDescription.from_record(fields["robot"], f"{where}: header")
        except InputError as exc:
            raise PlanFileError(str(exc)) from None
    if fields["status"] not in _STATUSES:
        raise PlanFileError(f"{where}: header.status: expected one of {', '.join(_STATUSES)}, got {fields['status']!r}")
    if fields["ctrl_dt_s"] <= 0.0 or fields["n_substeps"] < 1 or fields["support_window_s"] < 0.0:
        raise PlanFileError(f"{where}: header: ctrl_dt_s and support_window_s must be > 0 and >= 0, n_substeps >= 1")
    if "tick.qpos" not in arrays or "tick.qvel" not in arrays or "tick.t_s" not in arrays:
        raise PlanFileError(f"{where}: corrupt rollout file (missing tick.t_s, tick.qpos or tick.qvel)")
    n = arrays["tick.t_s"].shape[0] if arrays["tick.t_s"].ndim == 1 else -1
    qpos, qvel = arrays["tick.qpos"], arrays["tick.qvel"]
    nq = qpos.shape[1] if qpos.ndim == 2 else -1
    nv = qvel.shape[1] if qvel.ndim == 2 else -1
    if n < 1 or nq < 7 or nv < 6:
        raise PlanFileError(f"{where}: tick.t_s, tick.qpos, tick.qvel: shapes {arrays['tick.t_s'].shape}, "
                            f"{qpos.shape}, {qvel.shape}, expected (n,), (n, nq >= 7), (n, nv >= 6)")
    diverged = fields["status"] != "ok"
    for name, size in (("target_landing_m", 3), ("start_com_m", 3), ("planned_liftoff_vel_mps", 3),
                       ("final_qpos", nq), ("final_qvel", nv)):
        if name not in header:
            raise PlanFileError(f"{where}: header.{name}: missing")
        raw = header[name]
        if not isinstance(raw, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw):
            raise PlanFileError(f"{where}: header.{name}: expected a list of {size} numbers, got {raw!r}"[:200])
        # A diverged run ends in the state that blew up.
        fields[name] = check_array(np.asarray(raw, dtype=float), (size,), f"{where}: header.{name}",
                                   finite=not (diverged and name.startswith("final_")))
    shapes = _tick_shapes(n, nq, nv)
    for name in TICK_FIELDS:
        key = f"tick.{name}"
        if name == "trunk_contact" and key not in arrays:
            key = "tick.body_contact"     # written before trunk contact was recorded apart: any non-foot contact
        if key not in arrays and name in _TICK_OPTIONAL:
            # Written before obstacle strikes were recorded: none.
            fill, dtype, shape = _TICK_OPTIONAL[name]
            fields[name] = np.full((n, *shape), fill, dtype=dtype)
            continue
        if key not in arrays:
            raise PlanFileError(f"{where}: corrupt rollout file (missing {key})")
        shape, kind = shapes[name]
        fields[name] = check_array(arrays[key], shape, f"{where}: tick.{name}", kind=kind,
                                   finite=name not in _TICK_NAN_OK)
    if not np.isin(fields["phase"], list(PHASES)).all():
        raise PlanFileError(f"{where}: tick.phase: codes outside {sorted(PHASES)}")
    # n: the run ended before any takeoff (a running jump whose trigger refused to jump).
    if not 0 <= fields["takeoff_start"] <= n or (fields["liftoff_after"] is not None
                                                  and not 0 <= fields["liftoff_after"] <= n):
        raise PlanFileError(f"{where}: header.takeoff_start / liftoff_after: outside the {n} ticks")
    scene = arrays.get("scene_mjcf")
    if scene is None or scene.shape != () or scene.dtype.kind != "U":
        raise PlanFileError(f"{where}: scene_mjcf: missing or not one string")
    fields["scene_mjcf"] = str(scene)
    return fields


# A replan record's fields (jumpcli.control.replan.ReplanRecord.as_dict) and their types.
_REPLAN_TYPES: dict[str, str] = {"t_s": "float", "status": "str", "cpu_ms": "float", "wall_ms": "float",
                                 "nlp_ms": "float", "iterations": "int", "charged_s": "float", "ready_s": "float",
                                 "intervals": "int", "landing_m": "list | None", "com_path_m": "list | None",
                                 "message": "str", "used_from_s": "float | None", "mass_scale": "float",
                                 "mu": "float | None", "started_s": "float | None"}


def _checked_replan(record: Any, where: str) -> dict[str, Any]:
    """One replan record of a rollout header, checked: every field of its type, a known status, the landing
    point 3 numbers and the COM path rows of 3 (both finite)."""
    from jumpcli.control.replan import REPLAN_STATUSES

    if not isinstance(record, dict):
        raise PlanFileError(f"{where}: expected a mapping, got {type(record).__name__}")
    out = {}
    for name, typ in _REPLAN_TYPES.items():
        if name in ("mass_scale", "mu", "started_s") and name not in record:
            # A file written before replans estimated the model, or recorded their start: the model's (mu,
            # started_s: not recorded).
            out[name] = 1.0 if name == "mass_scale" else None
            continue
        if name not in record:
            raise PlanFileError(f"{where}.{name}: missing")
        out[name] = check_scalar(record[name], typ, f"{where}.{name}")
    if out["status"] not in REPLAN_STATUSES:
        raise PlanFileError(f"{where}.status: expected one of {', '.join(REPLAN_STATUSES)}, got {out['status']!r}")
    for name, shape in (("landing_m", (3,)), ("com_path_m", (out["intervals"] + 1, 3))):
        if out[name] is not None:
            try:
                arr = np.asarray(out[name], dtype=float)
            except (TypeError, ValueError):
                raise PlanFileError(f"{where}.{name}: expected numbers") from None
            out[name] = check_array(arr, shape, f"{where}.{name}").tolist()
    return out


def load_rollout(path: Path) -> Rollout:
    """Read a rollout file written by :func:`save_rollout`; its metrics are recomputed from the ticks.

    Every field is checked at load: header types, each tick array's shape (n ticks, the
    model's nq and nv), dtype and finite entries (NaN only where it means "not in takeoff"),
    phase codes, and the tracked plan as :func:`jumpcli.plan.planfile.plan_from_arrays` checks one.

    Raises:
        PlanFileError: missing, foreign, corrupt, or of another schema version.
    """
    path = Path(path)
    header, arrays = _read_header(path)
    fields = _check_rollout_fields(path, header, arrays)
    tracked = {k[len(_TRACKED):]: v for k, v in arrays.items() if k.startswith(_TRACKED)}
    if tracked:
        where = f"{path} (its tracked plan)"
        tracked_header = checked_header(tracked, where, remedy="re-run it with `jumpcli track`")
        fields["tracked_plan"] = plan_from_arrays(tracked_header, tracked, where)
    fields["metrics"] = score(fields, fields["status"], fields["wall_time_s"])
    return Rollout(**fields)


def replan_summary_of(rollout: Rollout) -> dict[str, Any] | None:
    """:func:`jumpcli.control.replan.replan_summary` of ``rollout``'s replans (None: its controller does not
    replan)."""
    from jumpcli.control.replan import replan_summary

    return replan_summary(rollout.replans)


def rollout_summary(rollout: Rollout, path: Path | None = None) -> dict[str, Any]:
    """The ``track --json`` object: controller, motion, status, file and every metric."""
    out: dict[str, Any] = {"status": rollout.status, "motion": rollout.motion, "robot": rollout.robot_name,
                           "controller": rollout.controller,
                           "rollout_path": None if path is None else str(path),
                           "status_message": rollout.status_message}
    m = rollout.metrics.as_dict()
    out.update(m)
    out["tick_time_us"] = {"median": m["tick_time_us_median"], "p99": m["tick_time_us_p99"]}
    out["replan"] = replan_summary_of(rollout)
    out["options"] = rollout.options
    return out


# --------------------------------------------------------------------------- replay


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What re-simulating a rollout's applied torques gave.

    Attributes:
        com_pos_m (n, 3), foot_contact (n, 4): per tick, at the tick's start, as recorded.
        touchdown_tick: first foot contact after liftoff while falling (None if none).
        touchdown_com_m: (3,) COM at that tick (None if none).
        max_qpos_deviation: largest |qpos - recorded qpos| over the ticks replayed.
    """

    com_pos_m: np.ndarray
    foot_contact: np.ndarray
    touchdown_tick: int | None
    touchdown_com_m: np.ndarray | None
    max_qpos_deviation: float


def replay(rollout: Rollout) -> ReplayResult:
    """Re-simulate ``rollout`` from its scene, initial state, applied torques and push.

    No controller runs: MuJoCo is fed the recorded ``tau_applied_nm`` and ``push_force_n``
    tick by tick from ``qpos[0], qvel[0]``. With the same MuJoCo build the result is
    bit-identical to the recording.
    """
    from jumpcli.sim.simulation import Simulation

    sim = Simulation(scene_xml=rollout.scene_mjcf, ctrl_dt_s=rollout.ctrl_dt_s, robot=rollout.robot_description)
    sim.set_state(rollout.qpos[0], rollout.qvel[0], time_s=float(rollout.t_s[0]))
    n = rollout.n_ticks
    com = np.empty((n, 3))
    com_vel_z = np.empty(n)
    contact = np.empty((n, 4), dtype=bool)
    deviation = 0.0
    for i in range(n):
        state = sim.state()
        com[i] = state.com_pos_world_m
        com_vel_z[i] = state.com_vel_world_mps[2]
        contact[i] = state.foot_contact
        deviation = max(deviation, float(np.max(np.abs(sim.data.qpos - rollout.qpos[i]))))
        sim.set_trunk_force(rollout.push_force_n[i])
        sim.step(rollout.tau_applied_nm[i])
    ev = find_events(contact, com_vel_z, rollout.takeoff_start, rollout.ctrl_dt_s, rollout.liftoff_after)
    td = ev.touchdown
    return ReplayResult(com_pos_m=com, foot_contact=contact, touchdown_tick=td,
                        touchdown_com_m=None if td is None else com[td].copy(), max_qpos_deviation=deviation)


def replace_metrics(rollout: Rollout, metrics: TrackMetrics) -> Rollout:
    """The same rollout with other metrics (e.g. after rescoring)."""
    return dataclasses.replace(rollout, metrics=metrics)
