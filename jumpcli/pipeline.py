"""The commands' work, free of any CLI: resolve inputs, run the stages, write the files.

plan: motion file -> :class:`jumpcli.plan.planner.Plan` -> ``runs/<motion>/plan.npz``;
track: plan -> :class:`jumpcli.run.rollout.Rollout` -> ``runs/<motion>/track-<controller>.npz``;
report: run folders -> Rerun recording + landing rows; batch rows come from :func:`evaluate_motion`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from jumpcli.run import runs
from jumpcli.errors import InputError, PlanFileError
from jumpcli.plan.motion import MotionSpec, load_motion, resolve_motion_path
from jumpcli.atomic import check_writable
from jumpcli.plan.planfile import PLAN_KIND, check_plan_path, load_plan, plan_from_arrays, read_header, save_plan
from jumpcli.plan.planner import DEFAULT_RICCATI, Plan, plan_motion
from jumpcli.robots.description import RobotDescription, resolve_robot
from jumpcli.plan.trajopt import DEFAULT_MAX_ITER, DEFAULT_SOLVER, planning_code_sha256

__all__ = [
    "PlanResult",
    "ReportResult",
    "TrackResult",
    "evaluate_motion",
    "landing_row",
    "plan_file",
    "plan_summary",
    "planning_options",
    "report_runs",
    "resolve_plan",
    "stale_reason",
    "track_file",
    "track_options",
]


@dataclass(frozen=True)
class PlanResult:
    """A plan and its file: computed and written now, or (``reused``) an up-to-date one read back.

    ``stale``: why an existing plan file at that path was planned again (None if there was none
    or it was reused).
    """

    plan: Plan
    path: Path
    reused: bool = False
    stale: str | None = None


def default_plan_path(motion_name: str) -> Path:
    return runs.plan_path_for(motion_name)


def planning_options(solver: str = DEFAULT_SOLVER, max_iter: int = DEFAULT_MAX_ITER,
                     riccati: str = DEFAULT_RICCATI) -> dict[str, Any]:
    """The options a plan is planned with, as the plan file's header records them (``planning``), and the planning
    code's SHA-256 (``code``: :func:`jumpcli.plan.trajopt.planning_code_sha256`)."""
    return {"solver": solver, "max_iter": int(max_iter), "riccati": riccati, "code": planning_code_sha256()}


def robot_option(robot: str | None) -> RobotDescription | None:
    """The robot ``--robot`` names (a bundled name or a robot file, relative to the working directory), or None."""
    return None if robot is None else resolve_robot(robot, field="--robot")


def plan_file(motion: str, output: Path | None = None, solver: str = DEFAULT_SOLVER,
              max_iter: int = DEFAULT_MAX_ITER, riccati: str = DEFAULT_RICCATI, robot: str | None = None) -> PlanResult:
    """Plan the motion file or bundled motion ``motion`` (for ``robot``, ``--robot``: over the file's own
    ``robot``); write the plan file (atomically)."""
    desc = robot_option(robot)
    return _plan_spec(load_motion(resolve_motion_path(motion), desc), output, solver, max_iter, riccati=riccati)


def _plan_spec(spec: MotionSpec, output: Path | None, solver: str, max_iter: int, stale: str | None = None,
               riccati: str = DEFAULT_RICCATI, geometry_checked: bool = False) -> PlanResult:
    """Plan ``spec`` and write the plan file; ``geometry_checked``: the caller has checked a running jump's
    run-up and obstacle geometry already (``track`` does, with its run-up flags)."""
    path = check_plan_path(output if output is not None else default_plan_path(spec.name))   # before the work
    if spec.is_running and not geometry_checked:
        from jumpcli.run.running import check_running

        check_running(spec)      # the run-up and obstacle geometry `track` checks: refused alike, before planning
    plan = plan_motion(spec, solver=solver, max_iter=max_iter, riccati=riccati)
    save_plan(plan, path, planning_options(solver, max_iter, riccati))
    return PlanResult(plan=plan, path=path, stale=stale)


def stale_reason(path: Path, spec: MotionSpec, solver: str | None = None, max_iter: int | None = None) -> str | None:
    """Why the plan file at ``path`` is not an up-to-date plan of ``spec``, or None if it is.

    Up to date: written by this jumpcli version and planning code (the source's SHA-256) from the same
    motion text for the same robot (its name and its MJCF's hash), with the planning options asked for
    (``solver``, ``max_iter``; None: whichever it was planned with). What is compared is the header's
    ``jumpcli_version``, ``motion.text``, ``robot`` and ``planning`` (its ``code`` too).
    """
    try:
        header, _ = read_header(path)
    except PlanFileError as exc:
        return f"unreadable ({exc})"
    return _header_stale_reason(header, spec, solver, max_iter)


def _header_stale_reason(header: dict[str, Any], spec: MotionSpec, solver: str | None,
                         max_iter: int | None) -> str | None:
    """:func:`stale_reason` of a plan file's header, read already."""
    from jumpcli import __version__

    if header.get("jumpcli_version") != __version__:
        return f"written by jumpcli {header.get('jumpcli_version')}, this is {__version__}"
    motion = header.get("motion")
    if not isinstance(motion, dict) or motion.get("text") != spec.text:
        return f"planned from another text of {spec.name} than {spec.source}"
    planned_for = header.get("robot") or {"name": "mini_cheetah", "mjcf_sha256": None}
    robot = spec.robot
    if not isinstance(planned_for, dict) or planned_for.get("name") != robot.name:
        name = planned_for.get("name") if isinstance(planned_for, dict) else planned_for
        return f"planned for robot {name}, asked for {robot.name}"
    if planned_for.get("mjcf_sha256") not in (None, robot.mjcf_sha256):
        return f"planned for an earlier MJCF of {robot.name} (its sha256 differs)"
    planning = header.get("planning")
    if not isinstance(planning, dict):
        return "its header records no planning options"
    if planning.get("code") != planning_code_sha256():
        return "planned by other planning code than this jumpcli's (its jumpcli/plan or jumpcli/robots source differs)"
    for key, asked in (("solver", solver), ("max_iter", max_iter)):
        if asked is not None and planning.get(key) != asked:
            return f"planned with --{key.replace('_', '-')} {planning.get(key)}, asked for {asked}"
    return None


def _list(a: np.ndarray) -> list[float]:
    return [round(float(v), 6) for v in np.ravel(a)]


def plan_summary(plan: Plan, path: Path) -> dict[str, Any]:
    """The ``plan --json`` object."""
    pr = plan.prediction
    st = plan.stats
    return {
        "status": "ok",
        "motion": plan.spec.name,
        "robot": plan.spec.robot.name,
        "solver": st.solver,
        "solver_status": st.status,
        "solve_time_ms": round(st.solve_time_ms, 3),
        "build_time_ms": round(st.build_time_ms, 3),
        "iterations": st.iterations,
        "plan_path": str(path),
        "liftoff_time_s": round(pr.liftoff_time_s, 6),
        "liftoff_velocity": _list(pr.liftoff_com_vel_mps),
        "liftoff_omega_body": _list(pr.liftoff_omega_body_radps),
        "flight_time_s": round(pr.flight_time_s, 6),
        "predicted_landing": _list(pr.touchdown_com_pos_m),
        "target_landing": _list(plan.target_landing_m),
        "predicted_rotation_deg": round(pr.rotation_deg, 3),
        "target_rotation_deg": plan.spec.rotation.angle_deg,
        "riccati": plan.tracking.riccati,
        "riccati_substeps": plan.tracking.riccati_substeps,
        "choices": [c.as_dict() for c in plan.choices],
    }


# --------------------------------------------------------------------------- track


def _check_plan_robot(result: PlanResult, robot: RobotDescription | None) -> PlanResult:
    """``result`` if its plan was made for ``robot`` (None: any); else InputError, naming both."""
    if robot is None:
        return result
    planned = result.plan.spec.robot
    if planned.name != robot.name or planned.mjcf_sha256 != robot.mjcf_sha256:
        what = (f"robot {planned.name}" if planned.name != robot.name
                else f"another MJCF of {robot.name} (sha256 {planned.mjcf_sha256[:12]}...)")
        raise InputError(f"{result.path}: planned for {what}, --robot asks for {robot.name} "
                         f"({robot.source}): a plan only runs on the robot it was made for; plan the motion "
                         f"for {robot.name} (`jumpcli plan {result.plan.spec.source} --robot {robot.name}`)")
    return result


def resolve_plan(target: str | None, solver: str | None = None, max_iter: int | None = None,
                 replan: bool = False, robot: RobotDescription | None = None) -> PlanResult:
    """The plan ``track`` runs: a plan file, a run folder, or with None the latest run's plan; or a
    motion file or bundled motion name, whose up-to-date plan in its default plan path is reused
    (:func:`stale_reason`) and otherwise planned and written there (``replan``: always).

    ``solver`` and ``max_iter`` (None: the defaults when planning, anything when reusing) apply to a
    motion only. ``robot`` (``--robot``): a motion is planned for it; a plan file or run folder must
    have been planned for it.

    Raises:
        InputError: nothing of that name, a rollout file given where a plan is expected, planning
            options given with a plan file or run folder, or a plan made for another robot than
            ``robot`` (exit 2);
        PlanFileError: a foreign or corrupt ``.npz``, one of another schema version, or a plan whose
            robot's MJCF has changed since (exit 5).
    """
    p = None if target is None else Path(target)
    if _names_a_plan(target):
        asked = [flag for flag, v in (("--replan", replan or None), ("--solver", solver), ("--max-iter", max_iter))
                 if v is not None]
        if asked:
            what = "the latest plan" if p is None else str(p)
            raise InputError(f"{asked[0]}: only when track plans a motion (a motion file or bundled name); "
                             f"{what} is already a plan")
    if p is None:
        path = runs.latest_run() / runs.PLAN_NAME
        return _check_plan_robot(PlanResult(load_plan(path), path, reused=True), robot)
    if p.is_dir():
        path = runs.run_files(p).plan_path
        return _check_plan_robot(PlanResult(load_plan(path), path, reused=True), robot)
    if p.suffix == ".npz":
        if not p.is_file():
            raise InputError(f"{p}: no such plan file")
        try:
            header, arrays = read_header(p, PLAN_KIND)
        except PlanFileError as exc:
            if p.name.startswith(runs.TRACK_PREFIX):
                raise InputError(f"{p}: a rollout file, not a plan; give its run folder {p.parent}") from None
            raise exc
        return _check_plan_robot(PlanResult(plan_from_arrays(header, arrays, str(p)), p, reused=True), robot)
    return plan_for_motion(load_motion(resolve_motion_path(target), robot), solver, max_iter, replan)


def plan_for_motion(spec: MotionSpec, solver: str | None = None, max_iter: int | None = None,
                    replan: bool = False, geometry_checked: bool = False) -> PlanResult:
    """The plan ``track`` runs for the loaded motion ``spec``: the up-to-date plan file in its default plan path
    (:func:`stale_reason`; read once), else planned and written there (``replan``: always; ``solver`` and
    ``max_iter`` as for :func:`resolve_plan`; ``geometry_checked``: as for planning, a running jump's
    geometry was checked already)."""
    path = default_plan_path(spec.name)
    stale = None
    if path.is_file():
        if replan:
            stale = "--replan"
        else:
            try:
                header, arrays = read_header(path)
            except PlanFileError as exc:
                stale = f"unreadable ({exc})"
            else:
                stale = _header_stale_reason(header, spec, solver, max_iter)
                if stale is None:
                    return PlanResult(plan_from_arrays(header, arrays, str(path)), path, reused=True)
    return _plan_spec(spec, None, DEFAULT_SOLVER if solver is None else solver,
                      DEFAULT_MAX_ITER if max_iter is None else max_iter, stale, geometry_checked=geometry_checked)


_SWEEP_PUSH_KEYS = ("force_n", "direction", "start_s", "duration_s")
# The standard deviations of the observation noise (jumpcli.run.track.StateNoise's fields, a test checks):
# a sweep's track.noise.<key>, TrackOptions' noise_<key>, `jumpcli track --noise-<key>` (dashes).
SWEEP_NOISE_KEYS = ("com_pos_m", "rot_rad", "com_vel_mps", "omega_radps", "foot_pos_m")
# vboc-replan's settings: a sweep's track.replan.<key>, TrackOptions' replan_<key>, `jumpcli track --replan-<key>`.
SWEEP_REPLAN_KEYS = ("rate_hz", "latency_s", "clock")
# TrackOptions field -> (its name in a sweep's track section, its `jumpcli track` option).
_OPTION_NAMES: dict[str, tuple[str, str]] = {
    "controller": ("controller", "--controller"), "friction_mu": ("friction", "--friction"),
    "mass_scale": ("mass_scale", "--mass-scale"), "inertia_scale": ("inertia_scale", "--inertia-scale"),
    "payload_kg": ("payload_kg", "--payload-kg"), "state_delay_ticks": ("delay_ticks", "--delay-ticks"),
    "seed": ("seed", "--seed"), "push_force_n": ("push.force_n", "--push-force"),
    "push_direction": ("push.direction", "--push-direction"), "push_start_s": ("push.start_s", "--push-start"),
    "push_duration_s": ("push.duration_s", "--push-duration"),
    **{f"noise_{k}": (f"noise.{k}", f"--noise-{k.replace('_', '-')}") for k in SWEEP_NOISE_KEYS},
    **{f"replan_{k}": (f"replan.{k}", f"--replan-{k.replace('_', '-')}") for k in SWEEP_REPLAN_KEYS},
}


def track_options(controller: str, opts: Mapping[str, Any] | None = None, source: str | None = None,
                  section: str = "track") -> Any:
    """:class:`jumpcli.run.track.TrackOptions` from the short option names of the CLI and sweep files.

    Keys: ``friction`` (ground mu), ``mass_scale``, ``inertia_scale``, ``payload_kg``,
    ``push`` (a mapping with ``force_n``, ``direction`` (3,), ``start_s``, ``duration_s``;
    start measured from the start of takeoff), ``delay_ticks`` (control ticks), ``seed``,
    ``noise`` (a mapping of standard deviations of white Gaussian noise on the observed state,
    :data:`SWEEP_NOISE_KEYS`: ``com_pos_m`` m, ``rot_rad`` rad, ``com_vel_mps`` m/s,
    ``omega_radps`` rad/s, ``foot_pos_m`` m; a key left out is 0), ``replan`` (``vboc-replan``'s settings,
    :data:`SWEEP_REPLAN_KEYS`: ``rate_hz``, ``latency_s``, ``clock``; a key left out keeps its default).
    ``source`` (a sweep file) prefixes the error messages, ``section`` names the part of it that
    holds the options (``track``, or a named variant ``variants.<name>``).

    Raises:
        InputError: an unknown key or a bad value, one line naming it.
    """
    from jumpcli.run.track import TrackOptions

    where = f"{source}: {section}" if source else "track"
    opts = dict(opts or {})
    kwargs: dict[str, Any] = {"controller": controller}
    rename = {"friction": "friction_mu", "mass_scale": "mass_scale", "inertia_scale": "inertia_scale",
              "payload_kg": "payload_kg", "delay_ticks": "state_delay_ticks", "seed": "seed"}
    # Options given as a mapping: option -> its keys; each key is the TrackOptions field <option>_<key>.
    grouped = {"push": _SWEEP_PUSH_KEYS, "noise": SWEEP_NOISE_KEYS, "replan": SWEEP_REPLAN_KEYS}
    for key, value in opts.items():
        if key in grouped:
            known = grouped[key]
            if not isinstance(value, Mapping):
                raise InputError(f"{where}.{key}: expected a mapping with {', '.join(known)}, got {value!r}")
            unknown = sorted(set(value) - set(known))
            if unknown:
                raise InputError(f"{where}.{key}.{unknown[0]}: unknown key (known: {', '.join(known)})")
            kwargs.update({f"{key}_{k}": tuple(v) if isinstance(v, list) else v
                           for k, v in value.items() if v is not None})
        elif key in rename:
            if value is not None:
                kwargs[rename[key]] = value
        else:
            raise InputError(f"{where}.{key}: unknown track option (known: {', '.join([*rename, *grouped])})")
    try:
        return TrackOptions(**kwargs)
    except InputError as exc:
        # Name the option as the user wrote it: --push-force on the command line, track.push.force_n in a sweep.
        msg = str(exc)
        for field, (short, cli) in _OPTION_NAMES.items():
            prefix = f"track option {field}:"
            if msg.startswith(prefix):
                msg = (f"{where}.{short}:" if source else f"{cli}:") + msg[len(prefix):]
                break
        raise InputError(f"{source}: {msg}" if source and not msg.startswith(where) else msg) from None


@dataclass(frozen=True)
class TrackResult:
    """A rollout, the file it was written to and the plan it tracked.

    A running jump (:mod:`jumpcli.run.running`) plans its takeoff during the run; ``plan`` is then
    the nominal plan (the plan file's) and ``run`` the :class:`jumpcli.run.running.RunResult`.
    """

    rollout: Any            # jumpcli.run.rollout.Rollout
    path: Path
    plan: Plan
    plan_path: Path
    run: Any = None         # jumpcli.run.running.RunResult for a running jump
    plan_reused: bool = False   # the plan was read from its file, not planned now
    plan_stale: str | None = None   # why an existing plan file was planned again


def _names_a_plan(target: str | None) -> bool:
    """``track``'s target is a plan (a plan file, a run folder, or None: the latest run's), not a motion."""
    if target is None:
        return True
    p = Path(target)
    return p.is_dir() or p.suffix == ".npz"


# RunOptions field -> (the name its errors use, the flag of jumpcli track).
_RUN_OPTION_FLAGS: dict[str, tuple[str, str]] = {"speed_mps": ("speed", "--speed"),
                                                 "plan_latency_s": ("plan_latency_s", "--plan-latency"),
                                                 "charge_clock": ("charge_clock", "--charge-clock")}


def run_options(speed_mps: float | None = None, plan_latency_s: float | None = None,
                charge_clock: str = "cpu") -> Any:
    """:class:`jumpcli.run.running.RunOptions` from ``jumpcli track``'s run-up flags; errors name the flag.

    Raises:
        InputError: a bad value, one line naming ``--speed``, ``--plan-latency`` or ``--charge-clock``.
    """
    from jumpcli.run.running import RunOptions

    try:
        return RunOptions(speed_mps=speed_mps, plan_latency_s=plan_latency_s, charge_clock=charge_clock)
    except InputError as exc:
        msg = str(exc)
        for name, flag in _RUN_OPTION_FLAGS.values():
            prefix = f"run option {name}:"
            if msg.startswith(prefix):
                raise InputError(f"{flag}:{msg[len(prefix):]}") from None
        raise


def _static_run_flags(run_opts: Any, spec: MotionSpec) -> None:
    """Raise if run-up flags were given for the static jump ``spec``."""
    from jumpcli.run.running import RunOptions

    flags = [flag for field, (_, flag) in _RUN_OPTION_FLAGS.items()
             if getattr(run_opts, field) != getattr(RunOptions(), field)]
    if flags:
        raise InputError(f"{flags[0]}: only for running jumps (a motion with an obstacle section); "
                         f"{spec.name} is a static jump")


def track_file(target: str | None, options: Any, output: Path | None = None,
               solver: str | None = None, run_opts: Any = None, *, max_iter: int | None = None,
               replan: bool = False, robot: str | None = None) -> TrackResult:
    """Resolve the plan (see :func:`resolve_plan`: ``solver``, ``max_iter``, ``replan``), simulate it
    with ``options``, write the rollout.

    The rollout goes to ``output`` or ``track-<controller>.npz`` beside the plan, atomically.
    A running motion (an ``obstacle`` section) runs the whole sequence instead
    (:func:`jumpcli.run.running.run_running`: stand, run-up, trigger, takeoff planned from the
    measured state, flight, landing, gait); it is checked (:func:`jumpcli.run.running.check_running`)
    before anything is planned, simulated or written. ``run_opts`` (:func:`run_options`: a
    run-up speed, a planning latency, the clock charged) applies to running jumps only. ``robot``
    (``--robot``): the robot to plan a motion for, or that a plan file must have been made for.
    """
    from jumpcli.run.rollout import check_rollout_path, save_rollout
    from jumpcli.run.running import RunOptions
    from jumpcli.run.track import run_track

    if output is not None:
        check_rollout_path(output)
    run_opts = RunOptions() if run_opts is None else run_opts
    desc = robot_option(robot)
    # The target is loaded and checked once: a motion here (then its plan reused or planned), a plan below.
    geometry = None
    if _names_a_plan(target):
        resolved = resolve_plan(target, solver=solver, max_iter=max_iter, replan=replan, robot=desc)
    else:
        motion = load_motion(resolve_motion_path(target), desc)
        if motion.is_running:
            from jumpcli.run.running import check_running

            geometry = check_running(motion, run=run_opts)     # before planning
        else:
            _static_run_flags(run_opts, motion)                  # before planning: nothing written
        # Planning checks a running jump's geometry at the file's speed: the check above was that one
        # unless --speed changed the speed.
        resolved = plan_for_motion(motion, solver, max_iter, replan,
                                   geometry_checked=geometry is not None and run_opts.speed_mps is None)
    spec = resolved.plan.spec
    if not spec.is_running:
        _static_run_flags(run_opts, spec)
    check_rollout_path(output if output is not None else runs.track_path_for(resolved.path.parent, options.controller))
    run = None
    if spec.is_running:
        from jumpcli.run.running import check_running, run_running

        if geometry is None:          # a plan file or run folder: not checked above
            geometry = check_running(spec, run=run_opts)
        run = run_running(spec, options, run=run_opts, plan_path=str(resolved.path), geometry=geometry)
        rollout = run.rollout
    else:
        rollout = run_track(resolved.plan, options, plan_path=str(resolved.path))
    path = output if output is not None else runs.track_path_for(resolved.path.parent, options.controller)
    save_rollout(rollout, path)
    return TrackResult(rollout=rollout, path=path, plan=resolved.plan, plan_path=resolved.path, run=run,
                       plan_reused=resolved.reused, plan_stale=resolved.stale)


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def replan_summary_of(rollout: Any) -> dict[str, Any] | None:
    from jumpcli.run.rollout import replan_summary_of as summary

    return summary(rollout)


def landing_row(plan: Plan, rollout: Any, path: Path | None = None) -> dict[str, Any]:
    """One landing result (a report table row, a batch result): what the plan asked, what the robot did."""
    m = rollout.metrics
    row = {
        "motion": rollout.motion,
        "robot": rollout.robot_name,
        "controller": rollout.controller,
        "status": rollout.status,
        "success": bool(m.success),
        "failures": list(m.failures),
        "target_landing": [float(v) for v in rollout.target_landing_m],
        "start_com": [float(v) for v in rollout.start_com_m],
        "touchdown_com": None if m.touchdown_com_m is None else list(m.touchdown_com_m),
        "landing_error_m": None if m.landing_error_m is None else list(m.landing_error_m),
        "landing_error_horizontal_m": _finite_or_none(m.landing_error_horizontal_m),
        "jump_distance_m": float(m.jump_distance_m),
        "landing_error_pct": _finite_or_none(m.landing_error_pct),
        "liftoff_velocity_error": None if m.liftoff_velocity_error_mps is None else list(m.liftoff_velocity_error_mps),
        "max_orientation_error_deg": _finite_or_none(m.max_orientation_error_deg),
        "torque_saturation_ticks": int(m.torque_saturation_ticks),
        "qp_failures": int(m.qp_failures),
        "solve_time_ms": float(plan.stats.solve_time_ms),
        "solver_iterations": int(plan.stats.iterations),
        "jump": (getattr(rollout, "run", None) or {}).get("jump"),     # running jumps: on time / late / refused
        "tick_time_us_median": _finite_or_none(m.tick_time_us_median),
        "real_time_factor": _finite_or_none(m.real_time_factor),
        "replan": replan_summary_of(rollout),      # vboc-replan: counts and times of its replans (else None)
        "rollout_path": None if path is None else str(path),
    }
    run = getattr(rollout, "run", None)
    if run:
        # A running jump planned its takeoff during the run: that plan's NLP time, and how the jump went.
        row["jump"] = run["jump"]
        if run.get("nlp_ms") is not None:
            row["solve_time_ms"] = float(run["nlp_ms"])
    return row


def evaluate_motion(spec: MotionSpec, controller: str, track_opts: Mapping[str, Any] | None = None,
                    keep_dir: Path | None = None, plan: Plan | None = None) -> dict[str, Any]:
    """Plan ``spec`` (unless ``plan``, ``plan_motion(spec)`` made in this process, is given) and track it
    with ``controller``; the batch's result row.

    Nothing is written unless ``keep_dir`` is given: then the plan and the rollout go into that
    run folder (``plan.npz``, ``track-<controller>.npz``) as ``jumpcli track`` would write them.

    Raises what planning raises (InputError, InfeasibleError, SolverError); the batch
    records those as failed cases.
    """
    from jumpcli.run.track import run_track

    options = track_options(controller, track_opts)
    plan = nominal = plan_motion(spec) if plan is None else plan
    if spec.is_running:
        from jumpcli.run.running import run_running

        result = run_running(spec, options, nominal=nominal)
        rollout = result.rollout
        plan = result.plan or plan
    else:
        rollout = run_track(plan, options)
    path = None
    if keep_dir is not None:
        from jumpcli.run.rollout import save_rollout

        save_plan(nominal, keep_dir / runs.PLAN_NAME)
        path = save_rollout(rollout, runs.track_path_for(keep_dir, controller))
    row = landing_row(plan, rollout, path)
    row["track_options"] = {k: v for k, v in (track_opts or {}).items()}
    return row


# --------------------------------------------------------------------------- report


@dataclass(frozen=True)
class ReportResult:
    """One run folder reported: its recording (None if not written) and one row per rollout."""

    run_dir: Path
    recording_path: Path | None
    rows: tuple[dict[str, Any], ...]


def _load_run(files: runs.RunFiles) -> tuple[Plan, list[Any]]:
    from jumpcli.run.rollout import load_rollout

    plan = load_plan(files.plan_path)
    rollouts = []
    for p in files.track_paths:
        r = load_rollout(p)
        if plan.spec.sha256 and r.motion_sha256 != plan.spec.sha256:
            raise InputError(f"{p}: tracked another motion file than {files.plan_path} "
                             f"(motion sha256 differs); re-run `jumpcli track {files.run_dir}`")
        sha = None if r.robot is None else r.robot.get("mjcf_sha256")
        if r.robot_name != plan.spec.robot.name or sha not in (None, plan.spec.robot.mjcf_sha256):
            raise InputError(f"{p}: tracked on robot {r.robot_name}, {files.plan_path} is planned for "
                             f"{plan.spec.robot.name}; re-run `jumpcli track {files.run_dir}`")
        rollouts.append(r)
    return plan, rollouts


def report_runs(args: Sequence[Path], *, record: bool = True, output: Path | None = None,
                spawn: bool = False, connect: str | None = None, figure: Path | None = None) -> list[ReportResult]:
    """Read the runs (default: the latest), write one Rerun recording per run, return the rows.

    Every run is read and checked before anything is written, so a bad argument writes
    nothing. Files of one run folder (its plan, rollout files) are one run: one recording.
    ``output`` names the recording when there is exactly one run (default ``<run>/report.rrd``).
    A running jump's recording also shows, in its Fig. 6 view, the running rollouts of the same
    motion from the other runs given.

    ``figure``: also draw the paper's Fig. 6 of the running jumps among the runs (one motion)
    as a PNG there (:func:`jumpcli.report.figures.plot_takeoff_comparison`), computed before anything
    is written.

    Raises:
        InputError: a bad path or option; ``figure`` not a ``.png``, matplotlib missing, no
            running jump that took off among the runs, or running jumps of several motions.
        PlanFileError: an unreadable or foreign run file.
    """
    if output is not None:
        check_writable(output, "a recording", (".rrd",))
    if figure is not None:
        check_writable(figure, "--figure", (".png",))
        from jumpcli.report.figures import require_matplotlib

        require_matplotlib()
    files = _merge_runs([runs.run_files(a) for a in args] if args else [runs.run_files(runs.latest_run())])
    if output is not None and len(files) != 1:
        raise InputError(f"{output}: -o/--output takes one run, got {len(files)}")
    loaded = [(f, *_load_run(f)) for f in files]
    if record:
        for f in files:
            check_writable(output or f.run_dir / runs.REPORT_NAME, "a recording", (".rrd",))
    comparison = None
    if figure is not None:
        from jumpcli.report.comparison import takeoff_comparison

        comparison = takeoff_comparison([r for _, _, rollouts in loaded for r in rollouts])
    results = []
    for f, plan, rollouts in loaded:
        rec_path = None
        if record:
            from jumpcli.report.comparison import is_running
            from jumpcli.report.recording import write_recording

            shas = {r.motion_sha256 for r in rollouts if is_running(r)}
            others = [r for g, _, rs in loaded if g is not f for r in rs if is_running(r) and r.motion_sha256 in shas]
            rec_path = write_recording(output or f.run_dir / runs.REPORT_NAME, plan, rollouts,
                                       spawn=spawn, connect=connect, comparison_rollouts=others)
        rows = tuple(landing_row(plan, r, p) for r, p in zip(rollouts, f.track_paths))
        results.append(ReportResult(run_dir=f.run_dir, recording_path=rec_path, rows=rows))
    if figure is not None:
        from jumpcli.report.figures import plot_takeoff_comparison

        plot_takeoff_comparison(comparison, figure)
    return results


def _merge_runs(files: Sequence[runs.RunFiles]) -> list[runs.RunFiles]:
    """One :class:`jumpcli.run.runs.RunFiles` per plan file: the rollout files given of one run folder
    are reported together (one recording), in the order first given, each once."""
    merged: dict[Path, runs.RunFiles] = {}
    for f in files:
        key = f.plan_path.resolve()
        if key in merged:
            known = merged[key]
            extra = tuple(p for p in f.track_paths if p.resolve() not in {q.resolve() for q in known.track_paths})
            merged[key] = runs.RunFiles(known.run_dir, known.plan_path, known.track_paths + extra)
        else:
            merged[key] = f
    return list(merged.values())


def track_summary(result: TrackResult) -> dict[str, Any]:
    """The ``track --json`` object: every metric under the names of issue 3, plus the file paths."""
    from jumpcli.run.rollout import rollout_summary

    out = rollout_summary(result.rollout, result.path)
    out.update({
        "plan_path": str(result.plan_path),
        "liftoff_time": out["liftoff_time_s"],
        "touchdown_time": out["touchdown_time_s"],
        "touchdown_com": out["touchdown_com_m"],
        "target_landing": out["target_landing_m"],
        "liftoff_velocity_error": out["liftoff_velocity_error_mps"],
        "solve_time_ms": float(result.plan.stats.solve_time_ms),
        "plan_reused": bool(result.plan_reused),
    })
    if result.run is not None:
        r = result.run
        out["run"] = r.rollout.run
        out["jump"] = r.jump
        if r.plan is not None:
            out["solve_time_ms"] = float(r.plan.stats.solve_time_ms)
    return out


# --------------------------------------------------------------------------- robots


def robot_facts(robot: RobotDescription) -> dict[str, Any]:
    """What ``jumpcli robots`` lists of a robot: its file and what is derived from its MJCF (JSON types)."""
    from jumpcli.sim.measure import robot_params

    p = robot_params(robot)
    return {
        "name": robot.name, "description": robot.description, "path": str(robot.source),
        "mjcf": str(robot.mjcf_path), "mjcf_sha256": robot.mjcf_sha256, "actuators": robot.actuators,
        "legs": list(robot.leg_names), "mass_kg": round(p.mass_kg, 4),
        "com_height_stand_m": round(p.com_height_stand_m, 4), "hip_height_stand_m": round(p.hip_height_stand_m, 4),
        "leg_length_m": round(p.leg_length_m, 4), "leg_reach_m": round(float(min(p.leg_reach_max_m)), 4),
        "force_bound_n": round(float(min(p.force_bound_n)), 1), "f_max_n": p.f_max_default_n,
        "top_speed_mps": p.top_speed_mps, "gait_period_s": p.gait_period_s,
        "torque_limit_nm": [round(float(v), 3) for v in p.torque_limit_nm[:3]],
    }


def robot_rows() -> list[dict[str, Any]]:
    """:func:`robot_facts` of every bundled robot, by name."""
    from jumpcli.robots.description import bundled_robots, load_robot_file

    return [robot_facts(load_robot_file(path)) for path in bundled_robots().values()]
