"""Benchmarks written to BENCHMARKS.md: planning speed on every bundled motion (the paper's Table I),
tracking, the paper's 40-jump study, running jumps, and robustness (one perturbation at a time).

Times are wall-clock medians over repeated solves after a warm-up, measured in
this process; the first solve of each motion (which builds the NLP) is reported
apart as the build cost. The IPOPT baseline is timed in the same run. Nothing
here is asserted by the tests: speed is measured, not tested.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import time
from pathlib import Path
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from jumpcli import cache
from jumpcli.atomic import atomic_path, write_text_atomic
from jumpcli.generalisation import generalisation_family
from jumpcli.plan.motion import bundled_motions, load_motion
from jumpcli.plan.planner import plan_motion
from jumpcli.plan.choices import resolve
from jumpcli.plan.reference import build_reference
from jumpcli.sim.measure import mini_cheetah
from jumpcli.plan.trajopt import clear_cache, solve_takeoff

# The paper's Table I (IPOPT on an Intel i7 laptop): motion -> (solve ms, iterations).
PAPER_TABLE_I: dict[str, tuple[float, int]] = {
    "spin180": (57.2, 10),
    "trot_gap": (110.0, 18),
    "trot_hurdle": (110.0, 18),
    "bound_platform": (118.6, 18),
}
PAPER_STATIC_RANGE = "62-78 (11-12 it)"
# The suites of `jumpcli bench --suite` (the CLI keeps a copy, so that its help imports nothing heavy; a test checks).
SUITES: tuple[str, ...] = ("planning", "tracking", "study", "running", "robustness", "generalisation", "robots",
                           "scaling")


def machine_description() -> str:
    """CPU model, core count, OS and Python version of this machine."""
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def _time_solver(spec, ref, robot, solver: str, repeats: int) -> dict[str, Any]:
    clear_cache()
    with cache.bypassed():      # the build itself, not a read of the user cache's graph
        first = solve_takeoff(spec, ref, robot, solver=solver)
    runs = [solve_takeoff(spec, ref, robot, solver=solver) for _ in range(repeats + 1)][1:]  # one more warm-up
    times = np.array([r.solve_time_ms for r in runs])
    return {
        "solver": solver,
        "build_ms": first.build_time_ms,
        "first_solve_ms": first.solve_time_ms,
        "median_ms": float(np.median(times)),
        "max_ms": float(times.max()),
        "iterations": runs[-1].iterations,
        "converged": all(r.success for r in runs) and first.success,
        "used": runs[-1].solver,
    }


def _solve_and_plan_times(spec, ref, robot, solver: str,  # noqa: ANN001 - a MotionSpec, Reference, RobotParams
                          repeats: int) -> tuple[dict[str, Any], dict[str, Any], float]:
    """``solver``'s and the IPOPT baseline's solve times (:func:`_time_solver`) and the whole plan stage's
    median over 3 plans, ms."""
    ours, base = _time_solver(spec, ref, robot, solver, repeats), _time_solver(spec, ref, robot, "ipopt", repeats)
    plan_ms = []
    for _ in range(3):
        t0 = time.perf_counter()
        plan_motion(spec, robot, solver=solver)
        plan_ms.append((time.perf_counter() - t0) * 1e3)
    return ours, base, float(np.median(plan_ms))


def _chosen(names: Sequence[str], only: Sequence[str] | None) -> list[str]:
    """``names`` in their order, restricted to ``only`` (None: all)."""
    return [n for n in names if only is None or n in only]


def bench_motions(motion: str | None, suites: Sequence[str]) -> list[str] | None:
    """The motions ``jumpcli bench --motion`` restricts the suites to (None: every one).

    Raises:
        InputError: not a bundled motion, or ``--motion`` with the study suite alone (a fixed sweep).
    """
    from jumpcli.errors import InputError

    if motion is None:
        return None
    if motion not in bundled_motions():
        raise InputError(f"--motion: not a bundled motion: {motion!r} (bundled: {', '.join(bundled_motions())})")
    if tuple(suites) in (("study",), ("robots",), ("scaling",)):
        raise InputError(f"--motion: the {suites[0]} suite is a fixed set of motions; give another --suite")
    return [motion]


def run_planning_bench(repeats: int, output: Path, data_dir: Path, solver: str = "auto",
                       motions: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Time every bundled motion (or those in ``motions``) with ``solver`` and the IPOPT baseline; write
    the CSV, JSON and markdown."""
    robot = mini_cheetah()
    rows = []
    bundled = bundled_motions()
    for name in _chosen(list(bundled), motions):
        path = bundled[name]
        spec = resolve(load_motion(path), robot)[0]
        ref = build_reference(spec, robot)
        ours, base, plan_median_ms = _solve_and_plan_times(spec, ref, robot, solver, repeats)
        paper = PAPER_TABLE_I.get(name)
        rows.append({
            "motion": name, "knots": spec.takeoff.knots, "dt_s": spec.takeoff.dt_s,
            "solver": ours["used"], "median_ms": ours["median_ms"], "max_ms": ours["max_ms"],
            "iterations": ours["iterations"], "build_ms": ours["build_ms"], "converged": ours["converged"],
            "ipopt_median_ms": base["median_ms"], "ipopt_max_ms": base["max_ms"], "ipopt_iterations": base["iterations"],
            "ipopt_converged": base["converged"], "plan_total_median_ms": plan_median_ms,
            "paper_ms": paper[0] if paper else None, "paper_iterations": paper[1] if paper else None,
        })
    meta = {**_meta(), "repeats": repeats, "solver": solver}
    if PROCESS_MOTION in _chosen(list(bundled), motions):
        meta["plan_process"] = time_plan_process(PROCESS_MOTION)
    _write_data(data_dir, "planning", rows, meta)
    write_section(output, "planning", _planning_markdown(rows, meta))
    return rows


# The motion whose `jumpcli plan` is timed as a fresh process (issue 12's target), and how often.
PROCESS_MOTION = "backflip"
PROCESS_REPEATS = 11


def time_plan_process(motion: str, repeats: int = PROCESS_REPEATS) -> dict[str, Any]:
    """Wall time, s, of ``jumpcli plan MOTION`` as a fresh process (the ``jumpcli`` script beside this Python, else
    the module; the user cache warm: one run first), median
    and max of ``repeats``, alternated with a bare ``python -c pass`` (the interpreter's own start) as the
    baseline in the same run."""
    import subprocess
    import sys
    import tempfile

    script = Path(sys.executable).with_name("jumpcli")        # the console script a user runs, if installed so
    launcher = [str(script)] if script.is_file() else [sys.executable, "-c", "from jumpcli.cli import main; main()"]
    plan_cmd = [*launcher, "plan", motion]

    def wall(cmd: list[str]) -> float:
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - t0

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [*plan_cmd, "-o", str(Path(tmp) / "plan.npz")]
        wall(cmd)                                   # fills the user cache (robot facts, the NLP's graph)
        ours, bare = [], []
        for _ in range(repeats):
            ours.append(wall(cmd))
            bare.append(wall([sys.executable, "-c", "pass"]))
    return {"motion": motion, "repeats": repeats, "median_s": float(np.median(ours)), "max_s": float(np.max(ours)),
            "python_median_s": float(np.median(bare))}


def _planning_markdown(rows: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    lines = [
        "## Planning speed (the paper's Table I)",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `make bench` "
        f"(`jumpcli bench`): per motion, the takeoff NLP solved {meta['repeats']} times after a warm-up; "
        "median and max wall time of the solver call alone. *build* is the one-off cost of building the NLP "
        "and solver in a fresh process (paid once per motion structure). *plan* is the whole `plan` stage "
        "(reference, NLP, 500 Hz resampling, linearisation, Riccati), median of 3, build excluded. The IPOPT "
        "baseline ran in the same process, same problem. Paper: IPOPT on an Intel i7 laptop.",
        "",
        "| motion | knots | dt (s) | solver | median (ms) | max (ms) | it | IPOPT median (ms) | IPOPT it | build (ms) | plan (ms) | paper (ms, it) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = f"{r['paper_ms']:.1f}, {r['paper_iterations']}" if r["paper_ms"] else PAPER_STATIC_RANGE
        flag = "" if r["converged"] else " (not converged)"
        lines.append(
            f"| {r['motion']} | {r['knots']} | {r['dt_s']:.3f} | {r['solver']}{flag} | {r['median_ms']:.1f} | {r['max_ms']:.1f} | "
            f"{r['iterations']} | {r['ipopt_median_ms']:.1f} | {r['ipopt_iterations']} | {r['build_ms']:.0f} | "
            f"{r['plan_total_median_ms']:.1f} | {paper} |")
    static = [r["median_ms"] for r in rows if r["knots"] == 13]
    running = [r["median_ms"] for r in rows if r["knots"] == 17]
    lines += ["",
              f"Worst median: {_f(max(static, default=None), '.1f')} ms over the 13-knot static motions "
              f"(target < 10 ms), {_f(max(running, default=None), '.1f')} ms over the 17-knot running jumps "
              "(target < 15 ms). Data: `benchmarks/planning.csv`, `benchmarks/planning.json`.", ""]
    proc = meta.get("plan_process")
    if proc:
        lines += [f"`jumpcli plan {proc['motion']}` as a fresh process, the user cache warm: median "
                  f"{proc['median_s']:.2f} s, max {proc['max_s']:.2f} s of {proc['repeats']} (target 0.5 s); "
                  f"a bare `python -c pass` in the same run, alternated with it: {proc['python_median_s']:.2f} s.", ""]
    return "\n".join(lines)


def write_section(path: Path, key: str, body: str) -> None:
    """Replace (or append) the section between ``<!-- key:start -->`` and ``<!-- key:end -->`` in ``path``."""
    start, end = f"<!-- {key}:start -->", f"<!-- {key}:end -->"
    text = path.read_text() if path.exists() else "# Benchmarks\n\nWritten by the benchmark commands; each section names its machine and date.\n\n"
    block = f"{start}\n{body}\n{end}"
    if start in text and end in text:
        text = text[: text.index(start)] + block + text[text.index(end) + len(end):]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    write_text_atomic(path, text)


# --------------------------------------------------------------------------- tracking

# Every bundled static motion, flip included (the same jump as backflip, in a file of its own).
STATIC_MOTIONS: tuple[str, ...] = ("forward_jump", "spin180", "backflip", "barrel_roll", "platform_jump",
                                   "platform_spin_off", "gap_jump", "flip")
# The paper's 40-jump study (Fig. 5): mean landing error, % of the jump distance.
PAPER_STUDY_PCT: dict[str, float] = {"vboc": 11.78, "open-loop": 19.2}
# The tracking suite's controllers: the paper's VBOC (OSQP), the same QP solved exactly by DAQP, open loop.
TRACKING_CONTROLLERS: tuple[str, ...] = ("vboc", "vboc-daqp", "open-loop")


# Rollouts per motion and controller in the tracking suite; the row is the one of median real-time factor.
TRACKING_REPEATS: int = 3


def run_tracking_bench(output: Path, data_dir: Path, motions: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Tick time, rollout speed and landing error of every bundled static motion (:data:`STATIC_MOTIONS`, or
    those of ``motions``), each of :data:`TRACKING_CONTROLLERS`; then each one's replanning (:func:`_replan_row`).

    Per motion: the controller alone (``time_ticks``, 2000 perturbed states, open loop as the
    baseline), then one MuJoCo rollout per controller whose own tick timer covers state in to
    torques out (observation, controller, QP, force-to-torque mapping, swing PD).
    """
    from jumpcli.control.takeoff import time_ticks
    from jumpcli.run.track import TrackOptions, make_controller, run_track

    robot = mini_cheetah()
    rows: list[dict[str, Any]] = []
    replan_rows: list[dict[str, Any]] = []
    first = True
    for name in _chosen(STATIC_MOTIONS, motions):
        plan = plan_motion(load_motion(bundled_motions()[name]), robot)
        if first:   # a process's first rollout per controller loads its compiled kernels (a one-off)
            for controller in TRACKING_CONTROLLERS:
                run_track(plan, TrackOptions(controller=controller))
            first = False
        micro = {c: time_ticks(make_controller(c, plan)) for c in TRACKING_CONTROLLERS}
        mine: dict[str, dict[str, Any]] = {}          # this motion's rows by controller
        for controller in TRACKING_CONTROLLERS:
            # Rollouts are deterministic but their speed is not (a shared machine): the one of median RTF.
            runs = sorted((run_track(plan, TrackOptions(controller=controller)) for _ in range(TRACKING_REPEATS)),
                          key=lambda run: run.metrics.real_time_factor or 0.0)
            m = runs[len(runs) // 2].metrics
            mine[controller] = row = {
                "motion": name, "controller": controller, "success": m.success, "failures": "; ".join(m.failures),
                "jump_distance_m": m.jump_distance_m, "landing_error_horizontal_m": m.landing_error_horizontal_m,
                "landing_error_pct": m.landing_error_pct,
                "tick_median_us": m.tick_time_us_median, "tick_p99_us": m.tick_time_us_p99,
                "controller_median_us": micro[controller].median_us, "controller_p99_us": micro[controller].p99_us,
                "real_time_factor": m.real_time_factor, "torque_saturation_ticks": m.torque_saturation_ticks,
                "qp_failures": m.qp_failures,
            }
            rows.append(row)
        replan_rows.append(_replan_row(plan, mine["vboc"]))
    meta = _meta()
    _write_data(data_dir, "tracking", rows, meta, {"replanning": replan_rows})
    write_section(output, "tracking", _tracking_markdown(rows, meta) + _replan_markdown(replan_rows))
    return rows


def _replan_row(plan: Any, vboc: dict[str, Any]) -> dict[str, Any]:
    """One unperturbed ``vboc-replan`` rollout of ``plan`` (its defaults: replans as fast as they get ready,
    each one's CPU time charged) beside the tracking row ``vboc`` of single-plan VBOC on the same plan:
    landings, replan counts, rates and times."""
    from jumpcli.run.rollout import replan_summary_of
    from jumpcli.run.track import TrackOptions, run_track

    rollout = run_track(plan, TrackOptions(controller="vboc-replan"))
    m = rollout.metrics
    summary = replan_summary_of(rollout)
    return {"motion": vboc["motion"], "success": m.success, "failures": "; ".join(m.failures),
            "landing_error_pct": m.landing_error_pct, "landing_error_horizontal_m": m.landing_error_horizontal_m,
            "vboc_success": vboc["success"], "vboc_landing_error_pct": vboc["landing_error_pct"],
            "vboc_landing_error_horizontal_m": vboc["landing_error_horizontal_m"],
            "replan_cpu_ms_median": None if summary is None else summary["cpu_ms_median"],
            **_replan_columns(summary)}


def _replan_markdown(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""

    def err(r: dict[str, Any], prefix: str = "") -> str:
        pct = r[f"{prefix}landing_error_pct"]
        return f"{pct:.2f} %" if pct is not None else _f(r[f"{prefix}landing_error_horizontal_m"], ".3f") + " m"

    lines = [
        "",
        "### Replanning during takeoff on every bundled static motion (issue 13)",
        "",
        "`vboc-replan` with its defaults (each replan starts the moment the one before is ready, from the "
        "state of the last tick by then; "
        "its CPU time is charged: the new plan takes over only once that time has passed in simulation), one "
        "unperturbed rollout per motion in this process, beside single-plan `vboc`. *rate*: replans per second "
        "of takeoff from the first to the last; *accepted*: the accepted ones' share of it; *charged*: the time "
        "charged per replan, median / 99th percentile. The robustness section below has the same controller "
        "under perturbations, on 2 worker processes.",
        "",
        "| motion | vboc | vboc-replan | replans | rate (Hz) | accepted (Hz) | dropped | failed | "
        "charged median / p99 (ms) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ok = "" if r["success"] else f" (failed: {r['failures']})"
        vok = "" if r["vboc_success"] else " (failed)"
        lines.append(f"| {r['motion']} | {err(r, 'vboc_')}{vok} | {err(r)}{ok} | {r['replans']} | "
                     f"{_f(r['replan_rate_hz'], '.0f')} | {_f(r['replan_accepted_rate_hz'], '.0f')} | "
                     f"{r['replans_dropped']} | {r['replans_failed']} | {_f(r['replan_solve_ms_median'], '.1f')} / "
                     f"{_f(r['replan_solve_ms_p99'], '.1f')} |")
    acc = [r["replan_accepted_rate_hz"] for r in rows if r["replan_accepted_rate_hz"] is not None]
    lines += ["", f"**vboc-replan**: {sum(r['success'] for r in rows)}/{len(rows)} succeed; accepted replans "
                  f"{_f(min(acc) if acc else None, '.0f')}-{_f(max(acc) if acc else None, '.0f')} Hz "
                  "(target, issue 13: >= 100 Hz on every bundled static motion, the time charged).", ""]
    return "\n".join(lines)


def _meta() -> dict[str, Any]:
    return {"date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "machine": machine_description()}


def _write_data(data_dir: Path, name: str, rows: list[dict[str, Any]], meta: dict[str, Any],
                extra: dict[str, Any] | None = None) -> None:
    """``name``.json (``meta``, ``extra``'s keys, ``rows``) and ``name``.csv (the rows) in ``data_dir``."""
    write_text_atomic(data_dir / f"{name}.json",
                      json.dumps({"meta": meta, **(extra or {}), "rows": rows}, indent=2) + "\n")
    with atomic_path(data_dir / f"{name}.csv") as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _f(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _optional_figure(output: Path, figure: Path | None, draw: Callable[[Path], None]) -> Path | None:
    """Draw ``figure`` (a path relative to the report ``output``'s folder, as the report links it) unless
    it is None; the path, or None if it could not be drawn (the figures are optional: matplotlib is an
    extra). A report written elsewhere (``-o``) keeps its figures beside it, not in the checkout's docs/."""
    if figure is None:
        return None
    try:
        draw(output.parent / figure)
    except Exception:  # noqa: BLE001 - the figure is optional (matplotlib extra)
        return None
    return figure


def _tracking_markdown(rows: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    lines = [
        "## Tracking: controller tick, rollout speed, landing error (static motions)",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `make bench` (`jumpcli bench --suite tracking`). "
        "*tick* is the rollout's own timer over each takeoff tick, state in to torques out (observation, "
        "controller incl. the QP solve, force-to-torque mapping, swing PD); *controller* is `command()` alone "
        "on 2000 perturbed plan states, which carry no joint angles: VBOC's QP there has no joint-torque rows "
        "(the rollout's tick has them, formed from the measured joints). Open loop (interpolating the planned forces) is the baseline in the same "
        "run. *vboc-daqp* is the VBOC with its QP (the same one, torque rows included) solved exactly by DAQP's "
        "dual active set instead of OSQP's ADMM. *RTF*: simulated seconds per wall second of the whole rollout (settle, takeoff, flight, 1.2 s of "
        "landing), MuJoCo 1 ms steps, one core, after one untimed rollout per controller that loads its compiled "
        f"kernels (numba's per-process start-up, paid once by a `jumpcli track` or a batch worker); each row is "
        f"the rollout of median RTF of {TRACKING_REPEATS}. Error: "
        "horizontal touchdown COM error, % of the planned jump distance (m for motions in place).",
        "",
        "| motion | controller | success | error | tick median / p99 (us) | controller median / p99 (us) | RTF | saturated ticks |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        err = (f"{r['landing_error_pct']:.2f} %" if r["landing_error_pct"] is not None
               else _f(r["landing_error_horizontal_m"], ".3f") + " m")
        ok = "yes" if r["success"] else f"no ({r['failures']})"
        lines.append(f"| {r['motion']} | {r['controller']} | {ok} | {err} | {_f(r['tick_median_us'], '.0f')} / "
                     f"{_f(r['tick_p99_us'], '.0f')} | {_f(r['controller_median_us'], '.0f')} / "
                     f"{_f(r['controller_p99_us'], '.0f')} | {_f(r['real_time_factor'], '.1f')} | "
                     f"{r['torque_saturation_ticks']} |")
    for c in dict.fromkeys(r["controller"] for r in rows):
        rs = [r for r in rows if r["controller"] == c]
        pct = [r["landing_error_pct"] for r in rs if r["landing_error_pct"] is not None]
        inplace = [r["landing_error_horizontal_m"] for r in rs
                   if r["landing_error_pct"] is None and r["landing_error_horizontal_m"] is not None]
        ticks = [r["tick_median_us"] for r in rs if r["tick_median_us"] is not None]
        lines += ["", f"**{c}**: {sum(r['success'] for r in rs)}/{len(rs)} succeed; mean error "
                      f"{_f(float(np.mean(pct)) if pct else None, '.2f')} % on the jumps that travel, "
                      f"{_f(float(np.mean(inplace)) if inplace else None, '.3f')} m in place; median of tick "
                      f"medians {_f(float(np.median(ticks)) if ticks else None, '.0f')} us; RTF median "
                      f"{float(np.median([r['real_time_factor'] for r in rs])):.1f}."]
    lines += ["", "Targets (issue 3): tick median < 100 us, p99 < 300 us; RTF > 10; VBOC mean < 5 % (travel), "
                  "< 3 cm (in place); (issue 12) tick median <= 50 us, p99 <= 150 us, OSQP's VBOC and the exact "
                  "path (vboc-daqp) both. Data: `benchmarks/tracking.csv`, `benchmarks/tracking.json`.", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- scaling (issue 12)

SCALING_MOTION = "forward_jump"
SCALING_KNOTS: tuple[int, ...] = (9, 13, 17, 21, 25, 29, 33)
SCALING_DURATIONS_S: tuple[float, ...] = (0.18, 0.24, 0.30, 0.36, 0.42)
SCALING_DURATION_KNOTS = 13
SCALING_SWEEP = "paper_study"
SCALING_SWEEP_CASES = 16            # the first cases of the sweep, VBOC only: each worker count runs the same ones
SCALING_WORKER_REPEATS = 3          # runs of the batch (and of the machine's ceiling) per worker count


def _scaled_spec(knots: int, duration_s: float):  # noqa: ANN202 - a MotionSpec
    """The scaling motion with a takeoff of ``knots`` knots over ``duration_s`` s (dt = duration / intervals)."""
    from jumpcli.plan.motion import motion_from_text

    text = bundled_motions()[SCALING_MOTION].read_text()
    dt = duration_s / (knots - 1)
    return motion_from_text(f"{text.rstrip()}\ntakeoff: {{knots: {knots}, dt: {dt:.6f}}}\n",
                            f"{SCALING_MOTION}[knots={knots}, takeoff={duration_s:g} s]")


def _scaling_row(knots: int, duration_s: float, repeats: int) -> dict[str, Any]:
    """NLP (fatrop and the IPOPT baseline) and whole-plan times of the scaling motion at one takeoff grid."""
    robot = mini_cheetah()
    row: dict[str, Any] = {"knots": knots, "duration_s": duration_s, "dt_s": duration_s / (knots - 1)}
    try:
        spec = resolve(_scaled_spec(knots, duration_s), robot)[0]
        ours, base, plan_median_ms = _solve_and_plan_times(spec, build_reference(spec, robot), robot, "auto", repeats)
    except Exception as exc:  # noqa: BLE001 - a grid the motion cannot be planned on is a row, not a crash
        return {**row, "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}"}
    return {**row, "solver": ours["used"], "median_ms": ours["median_ms"], "iterations": ours["iterations"],
            "build_ms": ours["build_ms"], "converged": ours["converged"], "ipopt_median_ms": base["median_ms"],
            "ipopt_iterations": base["iterations"], "plan_median_ms": plan_median_ms, "error": None}


def run_scaling_bench(output: Path, data_dir: Path, repeats: int = 5) -> dict[str, Any]:
    """Plan time against the takeoff's knots (its duration fixed) and against its duration (knots fixed), and a
    batch's wall time against its worker count; write the JSON and the markdown section."""
    from jumpcli.batch import expand_cases, load_sweep

    own_s = load_motion(bundled_motions()[SCALING_MOTION]).takeoff.duration_s     # the motion's own takeoff
    knots_rows = [_scaling_row(k, own_s, repeats) for k in SCALING_KNOTS]
    duration_rows = [_scaling_row(SCALING_DURATION_KNOTS, d, repeats) for d in SCALING_DURATIONS_S]
    cases = expand_cases(load_sweep(Path(SCALING_SWEEP), controllers=["vboc"]))[:SCALING_SWEEP_CASES]
    counts = range(1, (os.cpu_count() or 1) + 1)
    batch_s: dict[int, list[float]] = {w: [] for w in counts}
    ceiling_s: dict[int, list[float]] = {w: [] for w in counts}
    # The cases' own wall times summed (each row's, planning and tracking, inside its worker): against workers x
    # wall, what the workers spent outside their cases (start-up, waiting) and whether a case slows beside another.
    cases_s: dict[int, list[float]] = {w: [] for w in counts}
    task_loops = 0
    for _ in range(SCALING_WORKER_REPEATS):        # alternated, so a slow spell of the machine hits every count
        for w in counts:
            rows, wall = _timed_cases(cases, f"scaling-{w}", workers=w)
            batch_s[w].append(wall)
            cases_s[w].append(float(sum(r["wall_time_s"] for r in rows)))
            if not task_loops:                     # the ceiling's tasks as long as this batch's median case
                task_loops = _loops_for(float(np.median([r["wall_time_s"] for r in rows])))
            ceiling_s[w].append(_machine_wall(w, cases, task_loops)[1])
    workers_rows = [{"workers": w, "cases": len(cases), "wall_s": float(np.median(batch_s[w])),
                     "walls_s": batch_s[w], "cases_sum_s": float(np.median(cases_s[w])), "cases_sums_s": cases_s[w],
                     "ceiling_wall_s": float(np.median(ceiling_s[w])),
                     "ceiling_walls_s": ceiling_s[w]} for w in counts]
    fresh = [_fresh_first_batch(cases[0]) for _ in range(SCALING_WORKER_REPEATS)]
    result = {"meta": {**_meta(), "motion": SCALING_MOTION, "repeats": repeats, "sweep": SCALING_SWEEP,
                       "worker_start": _worker_start()},
              "knots": knots_rows, "duration": duration_rows, "workers": workers_rows,
              "fresh_first_batch": {"wall_s": float(np.median([f["wall_s"] for f in fresh])),
                                    "case_s": float(np.median([f["case_s"] for f in fresh])), "runs": fresh}}
    write_text_atomic(data_dir / "scaling.json", json.dumps(result, indent=2, default=str) + "\n")
    write_section(output, "scaling", _scaling_markdown(result))
    return result


# A one-case batch in a fresh Python process: its wall time and its case's own, s, as JSON on stdout.
_FRESH_FIRST_BATCH = """
import json, pickle, sys, tempfile, time
from pathlib import Path
from jumpcli.batch import run_batch
case = pickle.loads(sys.stdin.buffer.read())
with tempfile.TemporaryDirectory() as tmp:
    t0 = time.perf_counter()
    (row,) = run_batch([case], Path(tmp) / "one.jsonl", workers=1)
    print(json.dumps({"wall_s": time.perf_counter() - t0, "case_s": row["wall_time_s"]}))
"""


def _fresh_first_batch(case: Any) -> dict[str, float]:
    """What the first batch of a fresh process costs: ``case`` alone on one worker, in a new Python process (from
    the pool's start to its row, the workers' start-up included: the fork server's imports and warm-up, or a
    spawned worker's); its wall time and its case's own, s."""
    import pickle
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _FRESH_FIRST_BATCH], input=pickle.dumps(case), check=True,
                         capture_output=True).stdout
    return json.loads(out.decode().splitlines()[-1])


def _worker_start() -> str:
    """How this process's batch pool starts its workers (:func:`jumpcli.batch._fork_context`)."""
    from jumpcli import batch

    failed = batch._fork_server["failed"]
    return f"spawn ({failed})" if failed else "forkserver" if batch._fork_server["started"] else "spawn"


def _loops_for(seconds: float) -> int:
    """Loops of :func:`jumpcli.batch.cpu_task` that take about ``seconds`` of CPU on this machine, now."""
    from jumpcli.batch import cpu_task

    probe = 200_000
    t0 = time.process_time()
    cpu_task(probe)
    rate = probe / max(time.process_time() - t0, 1e-6)
    return max(1, int(rate * seconds))


def _machine_wall(workers: int, cases: Sequence[Any], loops: int) -> tuple[list[dict[str, Any]], float]:
    """The machine's ceiling for ``cases``: the batch runner on ``workers`` processes, the same pool, groups and
    results file, each case replaced by ``loops`` of fixed CPU work (:func:`jumpcli.batch.ceiling_case`); its rows
    and wall time, s (the pool's start-up and shut-down included, as a batch's are)."""
    from functools import partial

    from jumpcli.batch import ceiling_case

    return _timed_cases(cases, f"ceiling-{workers}", workers, case_runner=partial(ceiling_case, loops=loops))


def _scaling_markdown(res: dict[str, Any]) -> str:
    meta = res["meta"]

    def grid_table(rows: list[dict[str, Any]]) -> list[str]:
        out = ["| knots | takeoff (s) | dt (s) | fatrop median (ms) | it | IPOPT median (ms) | IPOPT it | build (ms) "
               "| plan (ms) |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r.get("error"):
                out.append(f"| {r['knots']} | {r['duration_s']:.2f} | {r['dt_s']:.4f} | {r['error']} | | | | | |")
                continue
            flag = "" if r["converged"] else " (not converged)"
            out.append(f"| {r['knots']} | {r['duration_s']:.2f} | {r['dt_s']:.4f} | {r['median_ms']:.1f}{flag} | "
                       f"{r['iterations']} | {r['ipopt_median_ms']:.1f} | {r['ipopt_iterations']} | {r['build_ms']:.0f} | "
                       f"{r['plan_median_ms']:.1f} |")
        return out

    w = res["workers"]
    one = w[0]["wall_s"] if w else None
    lines = ["## Scaling: plan time against the takeoff grid, batch time against workers", "",
             f"Measured {meta['date_utc']} on {meta['machine']} by `jumpcli bench --suite scaling`: the bundled "
             f"`{meta['motion']}` with its takeoff re-gridded (`takeoff: {{knots, dt}}`), the NLP solved "
             f"{meta['repeats']} times after a warm-up (median of the solver call; *it*: iterations, the "
             "joint-torque passes summed), IPOPT in the same process as the baseline, *build* the one-off NLP "
             "construction, *plan* the whole plan stage (median of 3).", "",
             "### Against the number of knots (the takeoff's duration fixed)", "", *grid_table(res["knots"]), "",
             f"### Against the takeoff's duration ({SCALING_DURATION_KNOTS} knots)", "",
             *grid_table(res["duration"]), "",
             f"### A batch against its workers (the first {w[0]['cases'] if w else 0} cases of `{meta['sweep']}`, "
             "VBOC, planning included)", "",
             f"Median wall time of {SCALING_WORKER_REPEATS} runs per worker count, the counts alternated, in one "
             f"process; its workers started by {meta.get('worker_start', 'spawn')} (a worker forked from the "
             "batch's fork server, which imported and warmed up once per process, or spawned, each importing and "
             "warming up in its first case: `jumpcli/batch_warmup.py`). The machine's own ceiling, measured beside "
             "it with the same machinery: the batch runner on the same cases, pool, groups and results file, each "
             "case's work replaced by fixed pure-Python CPU work as long as the batch's median case "
             "(`jumpcli.batch.ceiling_case`: the gap is the cases' own start-up in each worker, their spread and "
             "their contention). *cases* sums the cases' own wall times (planning and tracking, each in its "
             "worker); *outside* is what each worker spent outside its cases, (workers x wall - cases) / workers: "
             "start-up, imports, waiting.", "",
             "| workers | wall (s) | speed-up | cases (s) | outside, per worker (s) | ceiling: fixed tasks (s) "
             "| ceiling speed-up |", "|---|---|---|---|---|---|---|"]
    c_one = w[0].get("ceiling_wall_s") if w else None
    for r in w:
        ceiling = (f"{r['ceiling_wall_s']:.1f} | {c_one / r['ceiling_wall_s']:.2f}x" if r.get("ceiling_wall_s")
                   else "- | -")
        cases = r.get("cases_sum_s")
        spent = (f"{cases:.1f} | {(r['workers'] * r['wall_s'] - cases) / r['workers']:.2f}" if cases is not None
                 else "- | -")
        lines.append(f"| {r['workers']} | {r['wall_s']:.1f} | {one / r['wall_s']:.2f}x | {spent} | {ceiling} |")
    fresh = res.get("fresh_first_batch")
    if fresh:
        rest = ("the fork server's start-up and warm-up, paid once per process: the batches above, after this "
                "process's first, fork their workers warm" if meta.get("worker_start") == "forkserver" else
                "the spawned worker's start-up, which each batch above pays too")
        lines += ["", f"A fresh process's first batch (the first of these cases alone, one worker, a new Python "
                      f"process; median of {len(fresh['runs'])}): {fresh['wall_s']:.2f} s from the pool's start to "
                      f"its row, the case's own {fresh['case_s']:.2f} s of it; the rest is {rest}."]
    lines += ["", "Data: `benchmarks/scaling.json`.", ""]
    return "\n".join(lines)


def run_study_bench(output: Path, data_dir: Path, workers: int | None = None,
                    figure: Path | None = Path("docs/paper_study.png")) -> dict[str, Any]:
    """The paper's 40-jump study (bundled ``paper_study`` sweep), both controllers, planning included, timed."""
    from jumpcli.batch import summarise

    rows, wall = _timed_sweep("paper_study", workers)
    agg = summarise(rows)
    pairs: dict[str, dict[str, Any]] = {}
    for r in rows:
        pairs.setdefault(r["label"], {})[r["controller"]] = r
    both = [p for p in pairs.values() if all(p.get(c, {}).get("landing_error_pct") is not None
                                             for c in ("vboc", "open-loop"))]
    better = sum(p["vboc"]["landing_error_pct"] < p["open-loop"]["landing_error_pct"] for p in both)
    short = {c: sum(1 for r in rows if r["controller"] == c and r.get("landing_error_m") is not None
                    and _along(r) < 0) for c in ("vboc", "open-loop")}
    def draw_study(path: Path) -> None:
        from jumpcli.report.figures import plot_landing_study

        plot_landing_study(rows, path, title="40-jump study: landing error per desired landing position")

    figure = _optional_figure(output, figure, draw_study)
    result = {"meta": {**_meta(), "workers": workers or os.cpu_count(), "cases": len(rows)},
              "wall_s": wall, "vboc_better": better, "pairs": len(both), "short": short,
              "summary": [s.__dict__ for s in agg], "figure": None if figure is None else str(figure)}
    write_text_atomic(data_dir / "study.json", json.dumps({**result, "rows": rows}, indent=2, default=str) + "\n")
    write_section(output, "study", _study_markdown(result))
    return result


def _along(row: dict[str, Any]) -> float:
    """Signed error along the jump direction, m (< 0: landed short)."""
    d = np.asarray(row["target_landing"][:2]) - np.asarray(row["start_com"][:2])
    n = float(np.linalg.norm(d))
    return float(np.asarray(row["landing_error_m"][:2]) @ d / n) if n > 0 else 0.0


def _study_markdown(res: dict[str, Any]) -> str:
    meta = res["meta"]
    lines = [
        "## The paper's 40-jump study (Fig. 5)",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `make bench` (`jumpcli bench --suite study`; "
        "`make eval` runs the same sweep and prints it). 40 static jumps to targets at 0.15-0.5 m forward, "
        "lateral and diagonal (`motions/sweeps/paper_study.yaml`, beta -0.1, gamma 0.45), each planned and "
        f"tracked in MuJoCo with both controllers: {meta['cases']} cases on {meta['workers']} worker processes.",
        "",
        "| controller | cases | success | mean error % | median % | max % | mean solve (ms) | landed short | paper mean % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in res["summary"]:
        c = s["controller"]
        lines.append(f"| {c} | {s['count']} | {s['succeeded']}/{s['count']} | {_f(s['mean_error_pct'], '.2f')} | "
                     f"{_f(s['median_error_pct'], '.2f')} | {_f(s['max_error_pct'], '.2f')} | "
                     f"{_f(s['mean_solve_time_ms'], '.1f')} | {res['short'].get(c, 0)} | "
                     f"{_f(PAPER_STUDY_PCT.get(c), '.2f')} |")
    lines += ["", f"Wall time, planning included: **{res['wall_s']:.1f} s** (target < 60 s). VBOC lands closer "
                  f"than open loop on {res['vboc_better']}/{res['pairs']} targets (target >= 90 %)."]
    if res["figure"]:
        lines += ["", f"![landing error per desired landing position]({res['figure']})"]
    lines += ["", "Data: `benchmarks/study.json`.", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- running jumps

RUNNING_MOTIONS: tuple[str, ...] = ("pronk_jump", "bound_platform", "trot_gap", "trot_hurdle")
RUNNING_SPEEDS_MPS: tuple[float, ...] = (1.0, 1.3)


FIG6_MOTION: tuple[str, float] = ("trot_gap", 1.0)      # the paper's Fig. 6: the trot jump over a 25 cm gap


def run_running_bench(output: Path, data_dir: Path, figure: Path | None = Path("docs/fig6_trot_gap.png"),
                      motions: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Every bundled running jump at 1.0 and 1.3 m/s, both controllers: the whole sequence in MuJoCo.

    ``figure``: the paper's Fig. 6 of trot_gap at 1.0 m/s (VBOC and open loop) drawn there (PNG;
    skipped without matplotlib). ``motions``: only these running jumps, and no batch sweep.
    """
    from jumpcli.run.running import RunOptions, run_running
    from jumpcli.run.track import TrackOptions

    rows = []
    fig6_rollouts = []
    first = True
    for name in _chosen(RUNNING_MOTIONS, motions):
        spec = load_motion(bundled_motions()[name])
        if first:   # a process's first run per controller loads its compiled kernels (a one-off): untimed
            for controller in ("vboc", "open-loop"):
                run_running(spec, TrackOptions(controller=controller), run=RunOptions(speed_mps=RUNNING_SPEEDS_MPS[0]))
            first = False
        for speed in RUNNING_SPEEDS_MPS:
            for controller in ("vboc", "open-loop"):
                res = run_running(spec, TrackOptions(controller=controller), run=RunOptions(speed_mps=speed))
                m = res.rollout.metrics
                if (name, speed) == FIG6_MOTION:
                    fig6_rollouts.append(res.rollout)
                nlp = [a.nlp_ms for a in res.attempts]
                rows.append({
                    "motion": name, "speed_mps": speed, "controller": controller, "jump": res.jump,
                    "success": m.success, "failures": "; ".join(m.failures),
                    "landing_error_horizontal_m": m.landing_error_horizontal_m,
                    "landing_error_pct": m.landing_error_pct, "trigger_distance_m": res.trigger_distance_m,
                    "nlp_ms": [v for v in nlp if v is not None], "attempts": len(res.attempts),
                    "planning_ms": [a.planning_ms for a in res.attempts if a.plan is not None],
                    "real_time_factor": m.real_time_factor,
                })
    meta = _meta()
    _write_data(data_dir, "running", rows, meta)
    sweep = ""
    if motions is None:
        sweep_rows, wall = _timed_sweep("running_study")
        write_text_atomic(data_dir / "running_study.json", json.dumps({"meta": meta, "wall_s": wall,
                                                                       "rows": sweep_rows}, indent=2,
                                                                      default=str) + "\n")
        sweep = _running_sweep_markdown(sweep_rows, wall)

    def draw_fig6(path: Path) -> None:
        from jumpcli.report.comparison import takeoff_comparison
        from jumpcli.report.figures import plot_takeoff_comparison

        plot_takeoff_comparison(takeoff_comparison(fig6_rollouts), path)

    figure = _optional_figure(output, figure if fig6_rollouts else None, draw_fig6)
    fig6 = "" if figure is None else (
        f"\n### Fig. 6: {FIG6_MOTION[0]} at {FIG6_MOTION[1]:g} m/s, reference vs VBOC vs open loop over the takeoff\n\n"
        f"![takeoff tracking of the trot jump over the gap]({figure})\n")
    write_section(output, "running",
                  _running_markdown(rows, meta) + sweep + fig6)
    return rows


def _timed_sweep(name: str, workers: int | None = None) -> tuple[list[dict[str, Any]], float]:
    """Run the bundled sweep ``name`` (every case, a fresh results file); its rows and wall time, s."""
    from jumpcli.batch import expand_cases, load_sweep

    return _timed_cases(expand_cases(load_sweep(Path(name))), name, workers)


def _timed_cases(cases: Sequence[Any], name: str, workers: int | None = None,
                 case_runner: Callable[..., dict[str, Any]] | None = None) -> tuple[list[dict[str, Any]], float]:
    """Run ``cases`` (:class:`jumpcli.batch.Case`) through the batch runner on ``workers`` processes, into a
    fresh results file ``name``.jsonl in a temporary folder; the rows (in case order) and the wall time, s.
    ``case_runner``: what the workers run per case, if not the case itself (:func:`run_batch`)."""
    import tempfile

    from jumpcli.batch import run_batch

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rows = run_batch(cases, Path(tmp) / f"{name}.jsonl", workers=workers, case_runner=case_runner)
        return rows, time.perf_counter() - t0


def _running_sweep_markdown(rows: list[dict[str, Any]], wall_s: float) -> str:
    from jumpcli.batch import summarise

    lines = ["### Batch: trot gap jumps over speed and gap width", "",
             f"`motions/sweeps/running_study.yaml` (`jumpcli batch running_study`): {len(rows)} cases in "
             f"{wall_s:.0f} s wall on {os.cpu_count()} workers. A case refused (before simulating, or by the "
             "trigger when no cycle could take off in reach of the target) counts as failed.", "",
             "| speed (m/s) | gap (m) | VBOC | open loop |", "|---|---|---|---|"]
    cells: dict[tuple[str, str], dict[str, str]] = {}
    widest: dict[str, float] = {}
    for r in rows:
        label = r["label"]
        speed = label.split("initial.speed=")[1].split(",")[0].rstrip("]")
        width = label.split("obstacle.width=")[1].split(",")[0].rstrip("]")
        if r.get("status") != "ok":
            cell = f"refused: {r.get('status')}"
        elif r.get("jump") == "refused":
            cell = "refused by the trigger"
        else:
            err = r.get("landing_error_pct")
            cell = ("yes" if r.get("success") else "no") + (f", {err:.1f} %" if err is not None else ", no landing")
        cells.setdefault((speed, width), {})[r["controller"]] = cell
        if r["controller"] == "vboc" and r.get("success"):
            widest[speed] = max(widest.get(speed, 0.0), float(width))
    for (speed, width), c in sorted(cells.items(), key=lambda kv: (float(kv[0][0]), float(kv[0][1]))):
        lines.append(f"| {speed} | {width} | {c.get('vboc', '-')} | {c.get('open-loop', '-')} |")
    if widest:
        lines += ["", "Widest gap cleared with VBOC: " + ", ".join(
            f"{w:.2f} m at {sp} m/s" for sp, w in sorted(widest.items(), key=lambda kv: float(kv[0]))) + "."]
    lines += ["", "| controller | cases | success | mean error % | max % |", "|---|---|---|---|---|"]
    for sm in summarise(rows):
        lines.append(f"| {sm.controller} | {sm.count} | {sm.succeeded}/{sm.count} | {_f(sm.mean_error_pct, '.2f')} | "
                     f"{_f(sm.max_error_pct, '.2f')} |")
    return "\n".join(lines) + "\n"


def _running_markdown(rows: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    lines = [
        "## Running jumps (issue 5)",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `make bench` (`jumpcli bench --suite running`). "
        "Each run is the whole sequence in MuJoCo: stand, run-up with our locomotion controller, trigger, "
        "takeoff planned from the measured state (its CPU time charged to the run), flight, landing, 1 s of "
        "gait. *NLP* lists the solve times of the plans the trigger made (17 knots); *trigger* the distance "
        "from the COM to the obstacle's near edge when the used plan was triggered. One untimed run per "
        "controller goes first (it loads the compiled kernels: numba's per-process start-up).",
        "",
        "| motion | speed (m/s) | controller | jump | success | error | NLP (ms) | trigger (m) | RTF |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        err = (f"{r['landing_error_pct']:.1f} % ({r['landing_error_horizontal_m']:.3f} m)"
               if r["landing_error_pct"] is not None else "-")
        ok = "yes" if r["success"] else f"no ({r['failures']})"
        nlp = ", ".join(f"{v:.1f}" for v in r["nlp_ms"]) or "-"
        lines.append(f"| {r['motion']} | {r['speed_mps']:.1f} | {r['controller']} | {r['jump']} | {ok} | {err} | "
                     f"{nlp} | {_f(r['trigger_distance_m'], '.2f')} | {_f(r['real_time_factor'], '.1f')} |")
    all_nlp = [v for r in rows for v in r["nlp_ms"]]
    if all_nlp:
        lines += ["", f"Planning from the measured state: NLP median {float(np.median(all_nlp)):.1f} ms, "
                      f"p99 {float(np.percentile(all_nlp, 99)):.1f} ms over {len(all_nlp)} solves (target < 15 ms "
                      f"median); at 1.3 m/s that is {1.3 * float(np.median(all_nlp)) / 10:.1f} cm travelled while "
                      "the NLP solves (the paper: 12-24 cm)."]
    all_plan = [v for r in rows for v in r["planning_ms"]]
    if all_plan:
        lines += ["", f"The whole planning charged to the run (reference, NLP, flight prediction, linearisation, "
                      f"Riccati, the controller's set-up; CPU time): median {float(np.median(all_plan)):.0f} ms, "
                      f"max {max(all_plan):.0f} ms over {len(all_plan)} plans, {1.3 * float(np.median(all_plan)) / 10:.1f} cm "
                      "at 1.3 m/s; the trigger plans a whole gait cycle (0.25 s) ahead, so every plan was ready "
                      "before its takeoff cycle unless the table says late."]
    lines += ["", "Data: `benchmarks/running.csv`, `benchmarks/running.json`.", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- generalisation (issue 10)

# Below this planned jump distance a landing error is in metres (in place), as in jumpcli.run.metrics.
_IN_PLACE_M: float = 0.05


def summarise_generalisation(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per controller, overall and per family: cases, refused (planning said no, with its reason), planned,
    successes among the planned, mean landing error (% of the jump for those that travel, m in place)."""
    out: dict[str, Any] = {}
    for ctrl in sorted({r["controller"] for r in rows}):
        mine = [r for r in rows if r["controller"] == ctrl]
        groups: dict[str, list[dict[str, Any]]] = {"all": mine}
        for r in mine:
            groups.setdefault(generalisation_family(r["label"]), []).append(r)
        out[ctrl] = {}
        for fam, rs in groups.items():
            planned = [r for r in rs if r["status"] == "ok"]
            ok = [r for r in planned if r.get("success")]
            travel = [r["landing_error_pct"] for r in planned
                      if r.get("landing_error_pct") is not None and (r.get("jump_distance_m") or 0) >= _IN_PLACE_M]
            place = [r["landing_error_horizontal_m"] for r in planned
                     if r.get("landing_error_horizontal_m") is not None and (r.get("jump_distance_m") or 0) < _IN_PLACE_M]
            out[ctrl][fam] = {
                "cases": len(rs), "refused": len(rs) - len(planned), "planned": len(planned), "success": len(ok),
                "success_rate": len(ok) / len(planned) if planned else None,
                "mean_error_pct": float(np.mean(travel)) if travel else None,
                "mean_error_in_place_m": float(np.mean(place)) if place else None,
            }
    return out


def run_generalisation_bench(output: Path, data_dir: Path, workers: int | None = None,
                             figure: Path | None = Path("docs/generalisation.png")) -> dict[str, Any]:
    """The bundled ``generalisation`` sweep (motions written with defining keys only), both controllers."""
    rows, wall = _timed_sweep("generalisation", workers)
    summary = summarise_generalisation(rows)

    def draw(path: Path) -> None:
        from jumpcli.report.figures import plot_generalisation

        plot_generalisation(rows, summary, path)

    figure = _optional_figure(output, figure, draw)
    result = {"meta": {**_meta(), "workers": workers or os.cpu_count(), "cases": len(rows)}, "wall_s": wall,
              "summary": summary, "figure": None if figure is None else str(figure)}
    write_text_atomic(data_dir / "generalisation.json",
                      json.dumps({**result, "rows": rows}, indent=2, default=str) + "\n")
    write_section(output, "generalisation", _generalisation_markdown(result, rows))
    return result


def _generalisation_markdown(res: dict[str, Any], rows: Sequence[dict[str, Any]]) -> str:
    meta, summary = res["meta"], res["summary"]
    lines = [
        "## Generalisation: motions written with only the keys that define them",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `make bench` (`jumpcli bench --suite generalisation`), "
        f"{meta['workers']} workers, {res['wall_s']:.0f} s wall for {meta['cases']} cases. The bundled sweep "
        "`generalisation` (motions/sweeps/generalisation.yaml, drawn by `python -m jumpcli.generalisation`): "
        "static jumps in every direction with yaw, front flips and backflips, barrel rolls, onto and off "
        "platforms, across gaps, and running jumps out of a pronk, bound or trot; no takeoff, reference, "
        "weights or tracking key: the defaults choose. *refused*: planning said no (the limit it names); "
        "success and error are over the planned cases; error: % of the jump for those that travel, m in place.",
        "",
        "| family | controller | cases | refused | success (of planned) | mean error (travel) | mean error (in place) |",
        "|---|---|---|---|---|---|---|",
    ]
    fams = sorted({f for c in summary.values() for f in c if f != "all"}) + ["all"]
    for fam in fams:
        for ctrl, by in summary.items():
            g = by.get(fam)
            if g is None:
                continue
            rate = "-" if g["success_rate"] is None else f"{g['success']}/{g['planned']} ({100 * g['success_rate']:.0f} %)"
            name = f"**{fam}**" if fam == "all" else fam
            lines.append(f"| {name} | {ctrl} | {g['cases']} | {g['refused']} | {rate} | "
                         f"{_f(g['mean_error_pct'], '.2f')} % | {_f(g['mean_error_in_place_m'], '.3f')} m |")
    v = summary.get("vboc", {}).get("all")
    if v:
        lines += ["", f"**VBOC, all**: {v['refused']} of {v['cases']} refused ({100 * v['refused'] / v['cases']:.0f} %), "
                  f"{v['success']} of {v['planned']} planned succeed "
                  f"({100 * (v['success_rate'] or 0):.0f} %), mean error {_f(v['mean_error_pct'], '.2f')} % travelling, "
                  f"{_f(v['mean_error_in_place_m'], '.3f')} m in place. Targets (issue 10): at most 10 % refused, "
                  "at least 95 % of the planned succeed, mean error at most 5 % travelling and 3 cm in place."]
    bad = [r for r in rows if r["controller"] == "vboc" and (r["status"] != "ok" or not r.get("success"))]
    if bad:
        lines += ["", "VBOC cases refused or failed:", ""]
        for r in bad:
            why = r.get("error") if r["status"] != "ok" else (r.get("failures") or ["?"])[0]
            # The sweep's path as the repository names it, not this checkout's absolute one.
            why = str(why).replace(str(Path(__file__).resolve().parent.parent) + os.sep, "")
            lines.append(f"- `{r['label']}` ({'refused' if r['status'] != 'ok' else 'failed'}): {why[:220]}")
    if res.get("figure"):
        lines += ["", f"![success and landing error per family]({res['figure']})"]
    lines += ["", "Data: `benchmarks/generalisation.json`."]
    return "\n".join(lines)


# --------------------------------------------------------------------------- robustness (issue 13)

ROBUSTNESS_SWEEP = "robustness"          # motions/sweeps/robustness.yaml: motions, controllers, variants
ROBUSTNESS_WORKERS = 2


def perturbation_kind(variant: str | None) -> str:
    """The perturbation kind of a robustness variant: its name up to the first ``/`` (``push_40n/+x`` ->
    ``push_40n``, ``noise/seed2`` -> ``noise``, ``mass_x1.15`` itself); no variant is ``none``."""
    return (variant or "none").split("/")[0]


def robustness_cases(motions: Sequence[str] | None = None, variants: Sequence[str] | None = None,
                     controllers: Sequence[str] | None = None, sweep: Path = Path(ROBUSTNESS_SWEEP)) -> list[Any]:
    """The cases of the robustness sweep (:class:`jumpcli.batch.Case`), restricted to ``motions``, to the
    variants named in ``variants`` (names, or kinds: ``push_40n`` is its four directions) and to
    ``controllers`` (None: the sweep's); in the sweep's order.

    Raises:
        InputError: the sweep is bad, or a motion, variant or controller asked for is not in it.
    """
    import dataclasses

    from jumpcli.batch import expand_cases, load_sweep
    from jumpcli.errors import InputError

    sw = load_sweep(sweep, controllers)
    names = [label for label, _, _ in sw.motions]
    for m in motions or ():
        if m not in names:
            raise InputError(f"{sw.source}: motion {m!r} is not in the robustness sweep (it has: {', '.join(names)})")
    known = list(sw.variant_names)
    for v in variants or ():
        if v not in known and v not in {perturbation_kind(k) for k in known}:
            raise InputError(f"{sw.source}: no variant or kind {v!r} in the robustness sweep (it has: {', '.join(known)})")
    keep = [i for i, v in enumerate(known) if variants is None or v in variants or perturbation_kind(v) in variants]
    sw = dataclasses.replace(
        sw, motions=tuple(m for m in sw.motions if motions is None or m[0] in motions),
        track_variants=tuple(sw.track_variants[i] for i in keep), variant_names=tuple(known[i] for i in keep))
    return expand_cases(sw)


def robustness_motions() -> list[str]:
    """The motions of the bundled robustness sweep."""
    from jumpcli.batch import load_sweep

    return [label for label, _, _ in load_sweep(Path(ROBUSTNESS_SWEEP)).motions]


def _robustness_row(row: dict[str, Any]) -> dict[str, Any]:
    """One case of the robustness batch as a flat data row (CSV-friendly)."""
    failures = row.get("failures") or []
    ok = row.get("status") == "ok"
    return {
        "motion": row.get("motion"), "variant": row.get("variant"), "kind": perturbation_kind(row.get("variant")),
        "controller": row["controller"], "status": row.get("status"), "success": bool(row.get("success")),
        "failure": (failures[0] if failures else None) if ok else row.get("error"),
        "touched_down": ok and row.get("touchdown_com") is not None,
        "jump_distance_m": row.get("jump_distance_m"), "landing_error_pct": row.get("landing_error_pct"),
        "landing_error_horizontal_m": row.get("landing_error_horizontal_m"), "case_id": row["case_id"],
        **_replan_columns(row.get("replan")),
    }


# vboc-replan's summary (jumpcli.control.replan.replan_summary) -> the robustness row's columns.
_REPLAN_COLUMNS: dict[str, str] = {
    "count": "replans", "accepted": "replans_accepted", "dropped": "replans_dropped", "failed": "replans_failed",
    "rate_hz": "replan_rate_hz", "accepted_rate_hz": "replan_accepted_rate_hz",
    "solve_ms_median": "replan_solve_ms_median", "solve_ms_p99": "replan_solve_ms_p99",
}


def _replan_columns(summary: dict[str, Any] | None) -> dict[str, Any]:
    """A case's replanning as flat columns (None for a controller that does not replan)."""
    return {col: None if summary is None else summary.get(key) for key, col in _REPLAN_COLUMNS.items()}


def _replan_stats(rs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Replanning over the cases ``rs`` that replanned: replans attempted, accepted, dropped, failed in all;
    the mean rates achieved (Hz of takeoff); the median of the cases' median solve times and the largest of
    their 99th percentiles (ms charged). Empty when none replanned."""
    rp = [r for r in rs if r.get("replans") is not None]
    if not rp:
        return {}

    def agg(col: str, how: Callable[[list[float]], float]) -> float | None:
        vals = [float(r[col]) for r in rp if r.get(col) is not None]
        return float(how(vals)) if vals else None

    return {"replans": sum(r["replans"] for r in rp), "replans_accepted": sum(r["replans_accepted"] for r in rp),
            "replans_dropped": sum(r["replans_dropped"] for r in rp),
            "replans_failed": sum(r["replans_failed"] for r in rp),
            "replan_rate_hz": agg("replan_rate_hz", np.mean),
            "replan_accepted_rate_hz": agg("replan_accepted_rate_hz", np.mean),
            "replan_solve_ms_median": agg("replan_solve_ms_median", np.median),
            "replan_solve_ms_p99": agg("replan_solve_ms_p99", max)}


def robustness_summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per perturbation kind and controller (in the order they first appear in ``rows``, the flat rows of
    :func:`_robustness_row`): cases, successes, success rate, the mean landing error over the cases that
    touched down, in % of the jump distance for the jumps that travel (5 cm or more) and in m for those in
    place, how many did not touch down, and which motions failed (motion -> count)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["kind"], r["controller"]), []).append(r)
    out = []
    for (kind, controller), rs in groups.items():
        pct = [r["landing_error_pct"] for r in rs if r["touched_down"] and r["landing_error_pct"] is not None]
        in_place = [r["landing_error_horizontal_m"] for r in rs if r["touched_down"]
                    and r["landing_error_pct"] is None and r["landing_error_horizontal_m"] is not None]
        failed: dict[str, int] = {}
        for r in rs:
            if not r["success"]:
                failed[r["motion"]] = failed.get(r["motion"], 0) + 1
        ok = sum(r["success"] for r in rs)
        out.append({"kind": kind, "controller": controller, "cases": len(rs), "succeeded": ok,
                    "success_rate": ok / len(rs), "mean_error_pct": float(np.mean(pct)) if pct else None,
                    "travelling_landed": len(pct), "mean_error_m": float(np.mean(in_place)) if in_place else None,
                    "in_place_landed": len(in_place), "not_landed": sum(not r["touched_down"] for r in rs),
                    "failed_motions": failed, **_replan_stats(rs)})
    return out


def run_robustness_bench(output: Path, data_dir: Path, *, workers: int = ROBUSTNESS_WORKERS,
                         figure: Path | None = Path("docs/robustness.png"), motions: Sequence[str] | None = None,
                         variants: Sequence[str] | None = None,
                         controllers: Sequence[str] | None = None) -> dict[str, Any]:
    """The robustness sweep (``motions/sweeps/robustness.yaml``) through the batch runner on ``workers``
    processes: every motion unperturbed and under one perturbation at a time, each controller.

    Writes ``data_dir``/robustness.json (meta, the summary per kind and controller, a row per case) and
    .csv (the rows), the ``robustness`` section of ``output`` and, unless ``figure`` is None (or
    matplotlib is missing), the figure there: success and mean landing error per kind and controller.
    ``motions``, ``variants`` (names or kinds) and ``controllers`` restrict it (:func:`robustness_cases`).
    Returns the JSON's content.
    """
    cases = robustness_cases(motions, variants, controllers)
    batch_rows, wall = _timed_cases(cases, ROBUSTNESS_SWEEP, workers)
    rows = [_robustness_row(r) for r in batch_rows]
    summary = robustness_summary(rows)

    def draw(path: Path) -> None:
        from jumpcli.report.figures import plot_robustness

        plot_robustness(summary, path)

    figure = _optional_figure(output, figure, draw)
    common, changes = _variant_changes(cases)
    meta = {**_meta(), "sweep": f"motions/sweeps/{ROBUSTNESS_SWEEP}.yaml", "workers": workers, "cases": len(rows),
            "wall_s": wall, "motions": list(dict.fromkeys(r["motion"] for r in rows if r["motion"])),
            "controllers": list(dict.fromkeys(c.controller for c in cases)), "shared_options": common,
            "variants": changes, "figure": None if figure is None else str(figure)}
    _write_data(data_dir, "robustness", rows, meta, {"summary": summary})
    write_section(output, "robustness", _robustness_markdown(summary, rows, meta))
    return {"meta": meta, "summary": summary, "rows": rows}


def _flat_options(options: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Track options with nested mappings as dotted keys (``push.force_n``)."""
    out: dict[str, Any] = {}
    for key, value in options.items():
        if isinstance(value, dict):
            out.update(_flat_options(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _variant_changes(cases: Sequence[Any]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """The track options every variant of ``cases`` shares, and per variant what it sets besides (dotted keys)."""
    options = {c.variant: _flat_options(c.track_options) for c in cases}
    common = dict(next(iter(options.values()), {}))
    for o in options.values():
        common = {k: v for k, v in common.items() if k in o and o[k] == v}
    return common, {name: {k: v for k, v in o.items() if k not in common} for name, o in options.items()}


def _options_text(options: dict[str, Any]) -> str:
    return ", ".join(f"{k} {json.dumps(v)}" for k, v in options.items()) or "nothing"


def _robustness_markdown(summary: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
                         meta: dict[str, Any]) -> str:
    controllers = list(dict.fromkeys(s["controller"] for s in summary))
    kinds = list(dict.fromkeys(s["kind"] for s in summary))
    lines = [
        "## Robustness: one perturbation at a time (issue 13)",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `jumpcli bench --suite robustness`: the bundled "
        f"sweep `{meta['sweep']}` (`jumpcli batch robustness`), {meta['cases']} cases on {meta['workers']} "
        f"worker processes in {meta['wall_s']:.0f} s wall, planning included. Motions: "
        f"{', '.join(meta['motions'])}; controllers: {', '.join(controllers)}. Each motion runs under each "
        "variant below, one perturbation at a time; a variant's kind (the rows of the table) is its name up to "
        "the first `/`. Pushes act on the trunk, timed from the start of takeoff; mass, payload and inertia "
        "change the simulated robot only (the plan keeps the nominal model), friction the simulated ground "
        "(the plan keeps the motion's `physics.mu`); delay is in 2 ms control ticks; noise is white Gaussian "
        "on the observed state, per tick (standard deviations: COM position m, attitude rad, COM velocity m/s, "
        "angular velocity rad/s, feet m). Error: the horizontal touchdown COM error over the cases that "
        "touched down (success or not), % of the planned jump distance for the jumps that travel (5 cm or "
        "more), m for those in place; *not landed*: never touched down.",
        "",
        f"Every case: {_options_text(meta['shared_options'])}. The variants:",
        "",
        *[f"- `{name}`: {_options_text(changes)}" for name, changes in meta["variants"].items()],
        "",
        "| perturbation | controller | cases | success | mean error, travelling (%) | mean error, in place (m) "
        "| not landed | failed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        failed = ", ".join(f"{m} x{n}" if n > 1 else str(m) for m, n in s["failed_motions"].items()) or "-"
        lines.append(f"| {s['kind']} | {s['controller']} | {s['cases']} | {s['succeeded']}/{s['cases']} "
                     f"({100 * s['success_rate']:.0f} %) | {_f(s['mean_error_pct'], '.2f')} | "
                     f"{_f(s['mean_error_m'], '.3f')} | {s['not_landed']} | {failed} |")
    replanning = [s for s in summary if s.get("replans")]
    if replanning:
        lines += ["", "Replanning during takeoff (the controllers that replan): replans per second of takeoff "
                      "attempted and accepted (mean over the cases), in all how many were dropped (not ready "
                      "before the next was due, or after the liftoff) and failed (no plan: the one in use "
                      "stayed), and the time charged per replan (median of the cases' medians, largest 99th "
                      "percentile).", "",
                  "| perturbation | controller | replans | rate (Hz) | accepted (Hz) | dropped | failed "
                  "| solve median (ms) | solve p99 (ms) |", "|---|---|---|---|---|---|---|---|---|"]
        for s in replanning:
            lines.append(f"| {s['kind']} | {s['controller']} | {s['replans']} | {_f(s['replan_rate_hz'], '.0f')} | "
                         f"{_f(s['replan_accepted_rate_hz'], '.0f')} | {s['replans_dropped']} | "
                         f"{s['replans_failed']} | {_f(s['replan_solve_ms_median'], '.1f')} | "
                         f"{_f(s['replan_solve_ms_p99'], '.1f')} |")
    for c in controllers:
        rs = [r for r in rows if r["controller"] == c]
        perturbed = [r for r in rs if r["kind"] != "none"]
        lines += ["", f"**{c}**: {sum(r['success'] for r in rs)}/{len(rs)} succeed overall, "
                      f"{sum(r['success'] for r in perturbed)}/{len(perturbed)} of the perturbed cases."]
    # Successes per motion and kind: where each controller breaks.
    motions = list(dict.fromkeys(r["motion"] for r in rows))
    lines += ["", "Successes per motion and perturbation kind:", "",
              "| motion | controller | " + " | ".join(kinds) + " |", "|---|---|" + "---|" * len(kinds)]
    for m in motions:
        for c in controllers:
            cells = []
            for k in kinds:
                rs = [r for r in rows if r["motion"] == m and r["controller"] == c and r["kind"] == k]
                cells.append(f"{sum(r['success'] for r in rs)}/{len(rs)}" if rs else "-")
            lines.append(f"| {m} | {c} | " + " | ".join(cells) + " |")
    if meta.get("figure"):
        lines += ["", f"![success and mean landing error per perturbation kind and controller]({meta['figure']})"]
    lines += ["", "Data: `benchmarks/robustness.csv`, `benchmarks/robustness.json` (a row per case, the summary "
                  "per kind and controller).", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- robots

ROBOTS_WORKERS: int = 2


def _robot_sweeps(folder: Path, robot: Any) -> dict[str, Path]:
    """The robots suite's sweep files for ``robot`` (a bundled robot's parameters), written in ``folder``:
    the static motions, the 40-jump study, and each running jump at 1.0 m/s and the robot's top speed."""
    speeds = sorted({1.0, robot.top_speed_mps})
    out: dict[str, Path] = {}
    (folder / "static.yaml").write_text(f"name: static\nmotions: [{', '.join(STATIC_MOTIONS)}]\n")
    out["static"] = folder / "static.yaml"
    out["study"] = Path("paper_study")
    for name in RUNNING_MOTIONS:
        path = folder / f"{name}.yaml"
        path.write_text(f"name: {name}\nbase: {name}\nvary: {{initial.speed: [{', '.join(f'{v:g}' for v in speeds)}]}}\n")
        out[name] = path
    return out


def run_robots_bench(output: Path, data_dir: Path, robots: Sequence[str] | None = None,
                     workers: int = ROBOTS_WORKERS) -> dict[str, Any]:
    """The same motions on every bundled robot (or those of ``robots``), defaults only, both controllers: every
    bundled static motion, the paper's 40-jump study, each running jump at 1.0 m/s and the robot's top speed.

    Landing results only (success, error): timing belongs to the other suites. Writes ``robots.json`` and
    ``robots.csv`` in ``data_dir`` and the ``robots`` section of ``output`` (a column per robot).
    """
    import tempfile

    from jumpcli.batch import expand_cases, load_sweep, summarise
    from jumpcli.sim.measure import robot_params
    from jumpcli.robots.description import DEFAULT_ROBOT, bundled_robots, resolve_robot

    # The default robot first, then the others by name.
    names = list(robots) if robots else sorted(bundled_robots(), key=lambda n: (n != DEFAULT_ROBOT, n))
    rows: list[dict[str, Any]] = []
    facts: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            desc = resolve_robot(name)
            params = robot_params(desc)
            facts[name] = {"mass_kg": params.mass_kg, "f_max_n": params.f_max_default_n,
                           "top_speed_mps": params.top_speed_mps}
            folder = Path(tmp) / name
            folder.mkdir()
            for group, sweep in _robot_sweeps(folder, params).items():
                cases = expand_cases(load_sweep(sweep, robot=name))
                got, _ = _timed_cases(cases, f"{name}-{group}", workers)
                for r in got:
                    r["robot"], r["group"] = name, "study" if group == "study" else (
                        "static" if group == "static" else "running")
                rows.extend(got)
    study = {}
    for name in names:
        srows = [r for r in rows if r["robot"] == name and r["group"] == "study"]
        pairs: dict[str, dict[str, Any]] = {}
        for r in srows:
            pairs.setdefault(r["label"], {})[r["controller"]] = r
        both = [p for p in pairs.values() if all(p.get(c, {}).get("landing_error_pct") is not None
                                                 for c in ("vboc", "open-loop"))]
        study[name] = {"summary": [s.__dict__ for s in summarise(srows)], "pairs": len(both),
                       "vboc_better": sum(p["vboc"]["landing_error_pct"] < p["open-loop"]["landing_error_pct"]
                                          for p in both)}
    meta = {**_meta(), "workers": workers, "robots": names, "facts": facts}
    keep = ("robot", "group", "label", "motion", "controller", "status", "success", "failures", "landing_error_pct",
            "landing_error_horizontal_m", "jump_distance_m", "torque_saturation_ticks", "jump", "error")
    from jumpcli.plan.motion import bundled_motions_dir

    here = str(bundled_motions_dir()) + "/"

    def cell(v: Any) -> Any:      # bundled motions named as in the repository, not by this checkout's path
        text = json.dumps(v) if isinstance(v, (list, dict)) else v
        return text.replace(here, "motions/") if isinstance(text, str) else text

    flat = [{k: cell(r.get(k)) for k in keep} for r in rows]
    _write_data(data_dir, "robots", flat, meta, {"study": study})
    write_section(output, "robots", _robots_markdown(rows, study, meta))
    return {"rows": rows, "study": study, "meta": meta}


def _robot_cell(row: dict[str, Any] | None) -> str:
    """One result as a table cell: the error (% of the jump, or cm for a jump in place) and failed/success."""
    if row is None:
        return "-"
    if row.get("status") not in (None, "ok"):
        return f"not run: {row.get('status')}"
    pct = row.get("landing_error_pct")
    err = (f"{pct:.1f} %" if pct is not None else
           "-" if row.get("landing_error_horizontal_m") is None else f"{100 * row['landing_error_horizontal_m']:.1f} cm")
    return err if row.get("success") else f"**failed** ({err})"


def _robots_markdown(rows: list[dict[str, Any]], study: dict[str, Any], meta: dict[str, Any]) -> str:
    names = meta["robots"]
    head = "| motion | controller | " + " | ".join(names) + " |"
    rule = "|---|---|" + "---|" * len(names)
    lines = [
        "## The same motions on every robot",
        "",
        f"Measured {meta['date_utc']} on {meta['machine']} by `jumpcli bench --suite robots`: every bundled motion "
        "with each robot's own defaults (no per-robot key in any motion file), planned and tracked in MuJoCo with "
        "both controllers, landing results only (timing: the other sections). Robots: "
        + "; ".join(f"{n} ({meta['facts'][n]['mass_kg']:.2f} kg, f_max {meta['facts'][n]['f_max_n']:g} N, top speed "
                    f"{meta['facts'][n]['top_speed_mps']:g} m/s)" for n in names) + ". A cell is the landing error "
        "(% of the jump distance; cm for a jump in place) and whether the jump succeeded.",
        "",
        "### Static motions",
        "",
        head, rule,
    ]
    by = {(r["robot"], r["group"], r["label"], r["controller"]): r for r in rows}
    for motion in STATIC_MOTIONS:
        for c in ("vboc", "open-loop"):
            lines.append(f"| {motion} | {c} | " + " | ".join(_robot_cell(by.get((n, "static", motion, c))) for n in names)
                         + " |")
    lines += ["", "### The paper's 40-jump study", "",
              "| controller | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for c in ("vboc", "open-loop"):
        cells = []
        for n in names:
            s = next((x for x in study[n]["summary"] if x["controller"] == c), None)
            cells.append("-" if s is None else f"{s['succeeded']}/{s['count']} succeed, mean {_f(s['mean_error_pct'], '.2f')} %"
                                               f" (median {_f(s['median_error_pct'], '.2f')}, max {_f(s['max_error_pct'], '.1f')})")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    lines.append("| VBOC closer than open loop | " + " | ".join(
        f"{study[n]['vboc_better']}/{study[n]['pairs']}" for n in names) + " |")
    lines += ["", "### Running jumps (at 1.0 m/s and each robot's top speed)", "", head, rule]
    running = sorted({r["label"] for r in rows if r["group"] == "running"})
    for label in running:
        for c in ("vboc", "open-loop"):
            lines.append(f"| {label} | {c} | " + " | ".join(_robot_cell(by.get((n, "running", label, c))) for n in names)
                         + " |")
    from jumpcli.plan.motion import bundled_motions_dir

    here = str(bundled_motions_dir()) + "/"
    failed = [f"{r['robot']} {r['label']} {r['controller']}: "
              + str((r.get('failures') or [r.get('error')])[0]).replace(here, "motions/")
              for r in rows if r["group"] != "study" and not r.get("success") and r["controller"] == "vboc"]
    if failed:
        lines += ["", "VBOC's failures, first reason:", ""] + [f"- {f}" for f in failed]
    lines += ["", "Data: `benchmarks/robots.json` and `.csv`.", ""]
    return "\n".join(lines)
